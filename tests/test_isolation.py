"""The suite runs as a new user would: in a home of its own (conftest.py), and CI in a new empty one (.ci/run)."""

import os
import pwd
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_tests_run_in_a_temporary_home_and_no_variable_points_outside_it():
    home = Path.home()
    assert home != Path(pwd.getpwuid(os.getuid()).pw_dir)  # never the user's own
    assert home.parent == Path(tempfile.gettempdir()) and home.name.startswith("home-")
    leaks = [v for v in os.environ if v.startswith(("XDG_", "JUPYTER_")) or v in ("MPLCONFIGDIR", "IPYTHONDIR")]
    assert not leaks, f"{leaks} would point matplotlib, Jupyter or Ray outside the tests' home"


def test_ci_runs_the_test_command_in_a_new_empty_home():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    made = ci.index('home=$(mktemp -d)')
    exported = ci.index('export HOME="$home"')
    run = next(i for i, line in enumerate(ci) if line.startswith('bash -euo pipefail -c "$cmd"'))
    assert made < exported < run
    assert any("unset" in line and "XDG_" in line and "MPLCONFIGDIR" in line for line in ci[made:exported])


def test_what_a_killed_process_leaves_in_its_temporary_directory_is_inside_the_tests_own():
    """A notebook kernel is stopped with SIGKILL, before it can remove its temporary runs: they must land where the
    test run removes them at exit, not in the system's temporary directory."""
    made = subprocess.run([sys.executable, "-c", "from lambert_tutorial.notebook import always_trains, parameters\n"
                           "print(always_trains(parameters(), 'quick').runs, flush=True)\n"
                           "import os, signal; os.kill(os.getpid(), signal.SIGKILL)"],
                          capture_output=True, text=True)
    assert made.returncode == -signal.SIGKILL, made.stderr
    left = Path(made.stdout.strip())
    assert left.is_dir() and left.name.startswith("lambert-live-")  # not removed: atexit never ran
    ours = Path(os.environ["LAMBERT_TESTS_TMP"])
    assert left.parent == ours == Path(tempfile.gettempdir()) and ours.name.startswith("lambert-tests-")
    assert ours.parent == Path(os.environ["LAMBERT_TESTS_SYSTEM_TMP"])
