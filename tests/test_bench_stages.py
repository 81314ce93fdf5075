import json

from lambert_tutorial.bench.kernels import summary
from lambert_tutorial.bench.stages import run_bench, table
from lambert_tutorial.config import preset_config
from lambert_tutorial.runs.train import train


def test_summary_is_median_min_max():
    assert summary([3.0, 1.0, 2.0, 10.0]) == {"median": 2.5, "min": 1.0, "max": 10.0, "n": 4}


def test_bench_runs_on_the_quick_preset_and_writes_json(tmp_path, monkeypatch):
    import lambert_tutorial.bench.stages as bench

    calls = []
    monkeypatch.setattr(bench, "bench_versus_torch_ac", lambda updates, rounds, device: calls.append(rounds) or {
        "ours_cnn_gru": {"env_steps_per_s": summary([2.0]), "rollout_s": 1.0, "update_s": 0.5},
        "torch_ac_fps": summary([1.0]), "ratio_of_medians": 2.0})
    lines = []
    result = run_bench(tmp_path / "bench.json", device="cpu", preset="quick", updates=1, repeats=2, rounds=1,
                       print_fn=lines.append, progress=False)
    saved = json.loads((tmp_path / "bench.json").read_text())
    assert saved["device"] == "cpu" and saved["torch"] and saved["threads"] >= 1
    assert saved["lambert"]["update_samples_per_s"]["n"] == 2
    assert set(saved["end_to_end"]) == {"lambert", "lambert-noml", "cnn-gru"}
    for t in saved["end_to_end"].values():
        assert t["env_steps_per_s"]["median"] > 0 and t["rollout_s"] > 0 and t["update_s"] > 0
    assert [op["share"] for op in saved["lambert"]["update_profile"]] == sorted(
        (op["share"] for op in saved["lambert"]["update_profile"]), reverse=True)
    assert {"in_process", "subprocesses"} == set(saved["vector_env_steps_per_s"])
    if calls:  # torch-ac installed: the A/B comparison is in the table
        assert any("ratio ours / torch-ac" in line for line in lines)
    jobs = saved["jobs"]  # one training run with every thread against one per thread at once
    assert len(jobs["jobs_one_thread_each"]) == jobs["threads"] == saved["threads"]
    assert jobs["summed_ratio"] == sum(jobs["jobs_one_thread_each"]) / jobs["one_job_all_threads"] > 0
    assert saved["subnormals"].startswith("skipped: give --subnormals-run RUN")  # no trained run was named
    roofline = saved["lambert"]["shape_roofline"]  # the update's own matrix products, timed alone
    assert 0 < roofline["limit_s"] and roofline["share"] == roofline["limit_s"] / roofline["step_s"]
    assert {"qkv projection", "attention scores QK^T"} <= set(roofline["products"])
    assert any("of the shape-matched limit" in line for line in lines)
    assert lines == table(result) and len(lines) >= 7


def test_bench_only_runs_the_stages_asked_for(tmp_path):
    lines = []
    result = run_bench(tmp_path / "bench.json", device="cpu", preset="quick", repeats=1, print_fn=lines.append,
                       progress=False, only=("matmul_gflops",))
    assert "matmul_gflops" in result and "lambert" not in result and "end_to_end" not in result
    assert len(lines) == 3


def test_the_subnormals_stage_times_a_run_with_them_kept_and_flushed(tmp_path):
    run = train(preset_config("quick", "scratch", "lambert", 0), tmp_path / "runs", progress=False)
    lines = []
    result = run_bench(tmp_path / "bench.json", device="cpu", preset="quick", repeats=2, print_fn=lines.append,
                       progress=False, only=("subnormals",), subnormals_run=run)
    measured = result["subnormals"]
    assert measured["kept"]["n"] == measured["flushed"]["n"] == 2 and measured["kept"]["median"] > 0
    assert measured["ratio_of_medians"] == measured["flushed"]["median"] / measured["kept"]["median"]
    assert 0.0 <= measured["subnormal_attention_share"] < 1.0
    assert any(line.startswith(str(run)) and "of attention weights subnormal" in line for line in lines)
