"""`lambert-tutorial bench`: throughput of the update, of inference and of whole training, beside torch-ac."""

from __future__ import annotations

import importlib.util
import multiprocessing
import statistics
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from lambert_tutorial.agents import MODEL_NAMES
from lambert_tutorial.bench import STAGES
from lambert_tutorial.bench.kernels import bench_lambert_kernels, bench_matmul, kernel_lines, summary, timed
from lambert_tutorial.config import ExperimentConfig, preset_config
from lambert_tutorial.envs import GOTO_DOOR, N_ACTIONS, make_vector_env
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.files import write_json
from lambert_tutorial.runs.train import train
from lambert_tutorial.runtime import machine, resolve_device, subnormals_flushed


def bench_vector_env(cfg: ExperimentConfig, repeats: int, steps: int = 100) -> dict[str, dict]:
    """(e) env steps/s of the setting's N envs with random actions: in this process, or one subprocess each."""
    rng = np.random.default_rng(0)
    result = {}
    for name, processes in (("in_process", False), ("subprocesses", True)):
        envs = make_vector_env(cfg.env_ids, cfg.rollout.n_envs, processes, max_steps=cfg.envs.max_steps)
        envs.reset(cfg.seed)

        def run():
            for _ in range(steps):
                envs.step(rng.integers(0, N_ACTIONS, envs.num_envs))

        result[name] = summary(timed(run, repeats, steps * envs.num_envs))
        envs.close()
    return result


def training_rows(cfg: ExperimentConfig, updates: int) -> list[dict]:
    """The log rows of a fresh run of `updates` updates: fps, rollout_s and update_s as `train` measures them."""
    cfg.total_steps = updates * cfg.steps_per_update
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as out:
        train(cfg, Path(out), progress=False, on_update=rows.append)
    return rows


def timing(rows: list[dict]) -> dict:
    """Env steps/s over updates, and the median seconds of one update's rollout and of its PPO update."""
    return {"env_steps_per_s": summary([row["fps"] for row in rows]),
            "rollout_s": statistics.median(row["rollout_s"] for row in rows),
            "update_s": statistics.median(row["update_s"] for row in rows)}


def bench_end_to_end(preset: str, updates: int, device: str) -> dict[str, dict]:
    """(c) whole training, multitask, for each model (K and D as in the preset)."""
    results = {}
    for model in MODEL_NAMES:
        cfg = preset_config(preset, "multitask", model, 0)
        cfg.device = device
        results[model] = timing(training_rows(cfg, updates))
    return results


def run_fps(preset: str, updates: int, device: str, threads: int, seed: int) -> float:
    """Median env steps/s of a fresh lamBERT multitask run with `threads` torch threads (a process pool's job)."""
    torch.set_num_threads(threads)
    cfg = preset_config(preset, "multitask", "lambert", seed)
    cfg.device = device
    return timing(training_rows(cfg, updates))["env_steps_per_s"]["median"]


def bench_jobs(preset: str, updates: int, device: str) -> dict:
    """(f) the sweep's choice: one run with every thread against one run per thread at once (summed env steps/s)."""
    threads = torch.get_num_threads()
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=threads, mp_context=spawn) as pool:
        alone = pool.submit(run_fps, preset, updates, device, threads, 0).result()
        together = [f.result() for f in [pool.submit(run_fps, preset, updates, device, 1, seed)
                                         for seed in range(threads)]]
    return {"one_job_all_threads": alone, "jobs_one_thread_each": together, "threads": threads,
            "summed_ratio": sum(together) / alone}


def bench_versus_torch_ac(updates: int, rounds: int, device: str) -> dict:
    """(d) our cnn-gru vs torch-ac, both rl-starter-files' settings on GoToDoor-5x5, alternating A/B."""
    from lambert_tutorial.bench.torchac_baseline import TorchAcRun

    ours, theirs = [], []
    baseline = TorchAcRun(GOTO_DOOR)
    for _ in range(rounds):
        cfg = preset_config("starter", "scratch", "cnn-gru", 1)
        cfg.envs.scratch, cfg.device = (GOTO_DOOR,), device
        ours += training_rows(cfg, updates)
        theirs += baseline.fps(updates)
    mine = timing(ours)
    return {"ours_cnn_gru": mine, "torch_ac_fps": summary(theirs),
            "ratio_of_medians": mine["env_steps_per_s"]["median"] / statistics.median(theirs)}


def bench_subnormals(run: Path | None, repeats: int, batch: int = 256) -> dict | str:
    """(g) a trained run's model, one forward and backward pass on `batch` observations of its tasks (samples/s):
    subnormal floats kept, against flushed to zero as training does; and the share of subnormal attention weights."""
    if run is None:
        return "skipped: give --subnormals-run RUN, a trained run (an untrained network makes almost none)"
    cfg, agent, tokenizer = RunDir(run).load_agent()
    envs = make_vector_env(cfg.env_ids, batch, max_steps=cfg.envs.max_steps)
    obs, rng = envs.reset(seed=cfg.seed), np.random.default_rng(0)
    for _ in range(3):  # a few random steps, so that the views are not all first views
        obs = envs.step(rng.integers(0, N_ACTIONS, batch)).obs
    envs.close()
    tokens = tokenizer.encode(obs["image"], obs["mission"])

    def step() -> None:
        agent.zero_grad()
        out = agent(tokens)
        (out.logits.log_softmax(-1).sum() + out.value.sum()).backward()

    with torch.no_grad():  # where they come from: attention weights so small that they fall below float32's normals
        weights = torch.cat([a.flatten() for a in agent(tokens, need_weights=True).attentions or [torch.zeros(1)]])
    share = float(((weights != 0) & (weights < torch.finfo(torch.float32).tiny)).float().mean())
    kept, flushed = [], []
    for _ in range(repeats):  # alternating, so that a slower stretch of the machine hits both alike
        kept += timed(step, 1, batch)
        with subnormals_flushed():
            flushed += timed(step, 1, batch)
    return {"run": str(run), "subnormal_attention_share": share, "kept": summary(kept), "flushed": summary(flushed),
            "ratio_of_medians": statistics.median(flushed) / statistics.median(kept)}


def has_torch_ac() -> bool:
    return importlib.util.find_spec("torch_ac") is not None


def run_bench(out: Path, device: str = "auto", preset: str = "small", updates: int = 2, repeats: int = 5,
              rounds: int = 3, print_fn=print, progress: bool = True, only: tuple[str, ...] = STAGES,
              subnormals_run: Path | None = None) -> dict:
    """The figures of the benchmark's stages (`only`: a subset); writes `out` (bench.json) and prints a table."""
    dev = resolve_device(device)
    result = {**machine(), "device": str(dev), "preset": preset}
    cfg = preset_config(preset, "multitask", "lambert", 0)
    cfg.device = device
    stages = {
        "matmul_gflops": lambda: bench_matmul(dev, repeats),
        "lambert": lambda: bench_lambert_kernels(cfg, repeats, dev),
        "vector_env_steps_per_s": lambda: bench_vector_env(cfg, repeats),
        "end_to_end": lambda: bench_end_to_end(preset, updates, device),
        "versus_torch_ac": lambda: bench_versus_torch_ac(updates, rounds, device) if has_torch_ac() else
        "skipped: torch-ac is not installed (pip install -e '.[bench]')",
        "jobs": lambda: bench_jobs(preset, updates, device),
        "subnormals": lambda: bench_subnormals(subnormals_run, repeats),
    }
    stages = {name: stage for name, stage in stages.items() if name in only}
    with tqdm(stages.items(), desc="bench", unit="stage", disable=not progress) as bar:
        for name, stage in bar:
            bar.set_postfix_str(name)
            result[name] = stage()
    write_json(out, result)
    for line in table(result):
        print_fn(line)
    return result


def table(result: dict) -> list[str]:
    """The benchmark as aligned text lines: median [min, max]."""
    row = lambda name, s: f"{name:<48} {s['median']:>9,.0f}   [{s['min']:,.0f} – {s['max']:,.0f}]"
    lines = [f"{result['processor']} x{result['cpu_count']}, torch {result['torch']}, {result['threads']} threads, "
             f"device {result['device']}, preset {result['preset']}", f"{'measure':<48} {'median':>9}   [min – max]"]
    if "matmul_gflops" in result:
        lines.append(row("fp32 matrix product 1024 x 1024, GFLOP/s", result["matmul_gflops"]))
    if "lambert" in result:
        lines += kernel_lines(result["lambert"], row)
    if "vector_env_steps_per_s" in result:
        envs = result["vector_env_steps_per_s"]
        lines.append(row("multitask envs, random actions, in process", envs["in_process"]))
        lines.append(row("  the same, one subprocess per env", envs["subprocesses"]))
    split = lambda t: f"   rollout {t['rollout_s']:.1f} s + update {t['update_s']:.1f} s"
    for model, t in result.get("end_to_end", {}).items():
        lines.append(row(f"training env steps/s, multitask, {model}", t["env_steps_per_s"]) + split(t))
    versus = result.get("versus_torch_ac")
    if isinstance(versus, str):
        lines.append(f"versus torch-ac: {versus}")
    elif versus is not None:
        ours = versus["ours_cnn_gru"]
        lines.append(row("GoToDoor-5x5, ours cnn-gru env steps/s", ours["env_steps_per_s"]) + split(ours))
        lines.append(row("GoToDoor-5x5, torch-ac env steps/s", versus["torch_ac_fps"]))
        lines.append(f"{'ratio ours / torch-ac (medians)':<48} {versus['ratio_of_medians']:>9.2f}")
    if "jobs" in result:
        jobs = result["jobs"]
        lines.append(f"{'lamBERT training, 1 job x ' + str(jobs['threads']) + ' threads, env steps/s':<48} "
                     f"{jobs['one_job_all_threads']:>9,.0f}")
        lines.append(f"{'  ' + str(jobs['threads']) + ' jobs x 1 thread at once, summed':<48} "
                     f"{sum(jobs['jobs_one_thread_each']):>9,.0f}   ratio {jobs['summed_ratio']:.2f}")
    subnormals = result.get("subnormals")
    if isinstance(subnormals, str):
        lines.append(f"subnormals: {subnormals}")
    elif subnormals is not None:
        lines.append(f"{subnormals['run']}: {subnormals['subnormal_attention_share']:.2%} of attention weights subnormal")
        lines.append(row("  forward + backward samples/s, subnormals kept", subnormals["kept"]))
        lines.append(row("  the same, flushed to zero (as training does)", subnormals["flushed"]) +
                     f"   ratio {subnormals['ratio_of_medians']:.2f}")
    return lines
