"""The sweep on a Ray cluster: a local head on 127.0.0.1 trains the same runs as the sweep on this machine."""

import json
import os
import pwd
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import torch

from lambert_tutorial.cli.parser import main
from lambert_tutorial.runs.files import load_checkpoint
from lambert_tutorial.runs.sweep import sweep

# Ray binds a machine's network address unless told it is alone: loopback only, set before ray is first imported
os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
SWEEP = dict(seeds=(0,), models=("cnn-gru",), settings=("multitask", "transfer"))  # transfer waits for multitask
THREADS = 1  # each Ray task's CPUs, and so its torch threads; the local runs use the same


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# Deadlines for a slow, busy machine (the suite runs beside training runs): Ray's own defaults of seconds to a minute
# for a raylet to start, a worker to register and a health check to answer failed there once. Ray starts its workers
# at nice 15: beside training runs they would get a few percent of a core, and two tiny runs take minutes.
HEAD_START_S = 300
SLOW_MACHINE = {"RAY_worker_niceness": "0", "RAY_raylet_start_wait_time_s": "300",
                "RAY_worker_register_timeout_seconds": "300", "RAY_agent_register_timeout_ms": "300000",
                "RAY_health_check_timeout_ms": "60000", "RAY_health_check_failure_threshold": "20"}


@pytest.fixture(scope="module")
def ray_home():
    """An empty home for the Ray tests and a token of their own beside it: Ray 2.61 starts clusters with token
    authentication, and finds the token through RAY_AUTH_TOKEN_PATH, so nothing in the user's ~/.ray is read or made.
    The head inherits this environment and its workers inherit the head's; the driver is this process."""
    # in the system's temporary directory, not the tests' (conftest.py): Ray's socket paths must stay under 108
    # characters
    temp = Path(tempfile.mkdtemp(prefix="ray-", dir=os.environ["LAMBERT_TESTS_SYSTEM_TMP"]))
    home, token = temp / "home", temp / "auth_token"
    home.mkdir()
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    with pytest.MonkeyPatch.context() as env:
        env.setenv("HOME", str(home))
        env.setenv("RAY_AUTH_TOKEN_PATH", str(token))
        env.delenv("RAY_AUTH_TOKEN", raising=False)
        for name, value in SLOW_MACHINE.items():
            env.setenv(name, value)
        yield temp
    shutil.rmtree(temp, ignore_errors=True)


@pytest.fixture(scope="module")
def ray_head(ray_home):
    """A Ray head of 2 CPUs on 127.0.0.1, without dashboard, this process connected to it; stopped afterwards."""
    ray = pytest.importorskip("ray", reason="the sweep on Ray needs the cluster extra: pip install -e '.[cluster]'")
    assert ray.util.get_node_ip_address() == "127.0.0.1", "Ray would bind an address other than loopback"
    port = free_port()
    log = ray_home / "head.log"
    command = [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--block", "--node-ip-address",
               "127.0.0.1", "--port", str(port), "--ray-client-server-port", str(free_port()),
               "--dashboard-agent-listen-port", str(free_port()), "--num-cpus", "2", "--include-dashboard", "false",
               "--disable-usage-stats", "--temp-dir", str(ray_home / "ray")]
    with open(log, "w") as out:
        head = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + HEAD_START_S
        while "Ray runtime started" not in log.read_text():
            assert head.poll() is None and time.monotonic() < deadline, f"ray start failed:\n{log.read_text()}"
            time.sleep(0.2)
        ray.init(address=f"127.0.0.1:{port}")
        yield f"127.0.0.1:{port}"
    finally:
        ray.shutdown()
        head.terminate()  # `ray start --block` stops the processes of its head on SIGTERM
        head.wait(timeout=HEAD_START_S)


@pytest.fixture(scope="module")
def local_runs(tmp_path_factory):
    """The same runs trained one after another in this process, with the Ray tasks' thread count."""
    threads = torch.get_num_threads()
    torch.set_num_threads(THREADS)
    try:
        return sweep("quick", tmp_path_factory.mktemp("local"), progress=False, **SWEEP)
    finally:
        torch.set_num_threads(threads)


def assert_same_final_state(run: Path, reference: Path) -> None:
    """Bit for bit the same weights and Adam state at the end."""
    a, b = load_checkpoint(run / "checkpoint.pt"), load_checkpoint(reference / "checkpoint.pt")
    assert a["complete"] and b["complete"] and a["step"] == b["step"]
    assert a["agent"].keys() == b["agent"].keys()
    for name in a["agent"]:
        assert torch.equal(a["agent"][name], b["agent"][name]), name
    for param, state in a["optimizer"]["state"].items():
        for key, value in state.items():
            assert torch.equal(value, b["optimizer"]["state"][param][key]), (param, key)


def test_the_sweep_through_a_ray_head_trains_the_same_runs_as_the_sweep_here(ray_head, local_runs, tmp_path):
    from lambert_tutorial.runs.ray_sweep import ray_sweep

    runs = ray_sweep("quick", tmp_path, address=ray_head, cpus=THREADS, progress=False, **SWEEP)
    assert [r.relative_to(tmp_path) for r in runs] == [r.relative_to(r.parents[2]) for r in local_runs]
    for run, reference in zip(runs, local_runs):  # transfer included: it started from the finished multitask run
        assert_same_final_state(run, reference)
    assert (tmp_path / "runs.json").exists()


def test_a_run_whose_worker_dies_is_retried_and_ends_as_if_never_stopped(ray_head, local_runs, tmp_path):
    from lambert_tutorial.runs.ray_sweep import ray_sweep

    died = tmp_path / "died"

    def die_once_after_the_first_checkpoint(row: dict) -> None:  # runs on the worker
        if row["update"] == 1 and not died.exists():
            died.touch()
            os._exit(1)  # the worker is gone mid-run, holding the run's lock

    (run,) = ray_sweep("quick", tmp_path / "runs", address=ray_head, cpus=THREADS, progress=False,
                       on_update=die_once_after_the_first_checkpoint, **{**SWEEP, "settings": ("multitask",)})
    assert died.exists()
    stretches = json.loads((run / "history.json").read_text())["stretches"]
    assert [(s["from_step"], s["to_step"]) for s in stretches] == [(0, 64), (64, 128)]  # resumed, not started anew
    assert_same_final_state(run, local_runs[0])  # the multitask run


def test_ray_refused_in_one_line_where_it_is_not_installed(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now fails as if it were not installed
    assert main(["reproduce", "--preset", "quick", "--out", str(tmp_path / "runs"), "--ray"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'lambert-tutorial[cluster]'" in err
    assert not (tmp_path / "runs").exists()


def test_cuda_without_a_gpu_share_jobs_and_an_address_where_no_head_listens_are_refused(tmp_path, capsys):
    pytest.importorskip("ray", reason="the sweep on Ray needs the cluster extra: pip install -e '.[cluster]'")
    args = ["reproduce", "--preset", "quick", "--out", str(tmp_path / "runs"), "--ray", "--device", "cuda"]
    assert main(args) == 2
    assert "needs --ray-gpus above 0" in capsys.readouterr().err
    assert main(["reproduce", "--preset", "quick", "--out", str(tmp_path), "--ray", "--jobs", "2"]) == 2
    assert "--jobs is for the sweep on this machine" in capsys.readouterr().err
    nobody = f"127.0.0.1:{free_port()}"  # closed again: nothing listens there
    assert main(["reproduce", "--preset", "quick", "--out", str(tmp_path / "runs"), "--ray", nobody]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"no Ray head answers at {nobody}" in err and not (tmp_path / "runs").exists()


def reproduce_in_a_new_process(address: str, out: Path, env: dict) -> subprocess.CompletedProcess:
    """`lambert-tutorial reproduce --ray address` as a user would run it, in a process not connected to Ray."""
    command = [sys.executable, "-m", "lambert_tutorial", "reproduce", "--preset", "quick", "--out", str(out),
               "--ray", address]
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=HEAD_START_S)


def test_a_head_that_wants_a_token_the_driver_lacks_or_gets_wrong_is_refused_in_one_line(ray_head, ray_home,
                                                                                          tmp_path):
    wrong = tmp_path / "wrong_token"
    wrong.write_text(secrets.token_hex(32))
    no_token = {k: v for k, v in os.environ.items() if k != "RAY_AUTH_TOKEN_PATH"}  # and an empty HOME
    for env in (no_token, dict(os.environ, RAY_AUTH_TOKEN_PATH=str(wrong))):
        done = reproduce_in_a_new_process(ray_head, tmp_path / "runs", env)
        assert done.returncode == 2, done.stderr
        assert "Traceback" not in done.stderr, done.stderr  # Ray's own log lines come before; ours is the last
        line = done.stderr.splitlines()[-1]
        assert line.startswith("lambert-tutorial reproduce: error: "), done.stderr
        assert f"the Ray head at {ray_head} wants an authentication token" in line
        assert "ray get-auth-token" in line and "RAY_AUTH_TOKEN_PATH" in line
        assert not (tmp_path / "runs").exists()
    assert not (ray_home / "home" / ".ray").exists()  # Ray made no token of its own in the driver's home


def test_the_ray_tests_run_in_a_home_of_their_own_and_make_no_token_there(ray_head, ray_home):
    ray = pytest.importorskip("ray")
    home = ray_home / "home"
    assert Path.home() == home != Path(pwd.getpwuid(os.getuid()).pw_dir)  # not the user's real home
    assert ray.get(ray.remote(lambda: os.environ["HOME"]).remote()) == str(home)  # nor the workers'
    assert not (home / ".ray").exists()  # no ~/.ray/auth_token read or written: the token is RAY_AUTH_TOKEN_PATH's
    assert os.environ["RAY_AUTH_TOKEN_PATH"] == str(ray_home / "auth_token")
