#!/usr/bin/env python3
"""The GPU check: on a fresh GPU machine with this repository, install the project with a CUDA build of torch, run
`lambert-tutorial bench --device cuda` (the update in fp32 and in bf16) and 3 updates of the paper preset in each
precision, and write every figure to OUT/gpu_check.json, in under 8 minutes (each step has a time limit).

    python3 scripts/gpu_check.py OUT                # on the GPU machine (needs the package index)
    python3 scripts/gpu_check.py OUT --no-install   # with this Python's CUDA torch and install of the project
    python3 scripts/gpu_check.py OUT --dry-run      # the steps and their limits, nothing run
    python3 scripts/gpu_check.py OUT --smoke        # the same steps on CPU, quick preset, this Python's install

Only the standard library: it runs before anything is installed. A CUDA torch is installed first, at the version
constraints.txt pins (the tested one), so that no later step can bring a CPU build; constraints.txt then pins
everything else.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

REPO = Path(__file__).resolve().parents[1]
BUDGET_S = 470  # all steps together, under 8 minutes with the summary
TAIL_CHARS = 3000  # of each step's output, kept in the JSON


SETUP = ("venv", "install_cuda_torch", "install_project", "environment")  # the steps every later one needs


class Step(NamedTuple):
    name: str
    limit_s: int
    argv: list[str]


TORCH_PIN = re.compile(r"\s*torch\s*([=<>!~;\[]|$)")  # a requirement line of torch itself (not torchvision)


def tested_torch(constraints: Path) -> str:
    """The torch requirement to install first: the version constraints.txt pins, else the newest pyproject allows."""
    if constraints.is_file():
        for line in constraints.read_text().splitlines():
            if TORCH_PIN.match(line) and "==" in line:
                return "torch==" + line.split("==", 1)[1].split("+")[0].split("#")[0].strip()
    return "torch"


def constraints_without_torch(source: Path, work: Path) -> list[str]:
    """pip's `-c FILE` for the project's constraints minus torch (the CUDA build is already in), if it has any."""
    if not source.is_file():
        return []
    kept = [line for line in source.read_text().splitlines() if not TORCH_PIN.match(line)]
    (work / "constraints-no-torch.txt").write_text("\n".join(kept) + "\n")
    return ["-c", str(work / "constraints-no-torch.txt")]


ENVIRONMENT = ("import json, torch; print(json.dumps({'torch': torch.__version__, 'cuda': torch.version.cuda, "
               "'gpu': torch.cuda.get_device_name() if torch.cuda.is_available() else None, "
               "'cuda_available': torch.cuda.is_available()}))")
REQUIRE_GPU = ("; import sys; torch.cuda.is_available() or sys.exit('torch ' + torch.__version__ + ' sees no CUDA "
               "GPU (torch.version.cuda: ' + str(torch.version.cuda) + '); give --torch-index-url, e.g. "
               "https://download.pytorch.org/whl/cu130')")


def plan(args: argparse.Namespace, work: Path) -> list[Step]:
    """The check's steps in order: install (unless told not to), environment, bench, training in each precision."""
    steps = []
    # smoke: the least that runs every step, on CPU
    device, preset, repeats, train_steps = ("cpu", "quick", 1, 64) if args.smoke else ("cuda", "paper", 5, 3 * 8064)
    python = sys.executable  # with --no-install or --smoke: this Python, which has the project installed
    if not (args.no_install or args.smoke):
        venv = work / "venv"
        python = str(venv / "bin" / "python")
        index = ["--index-url", args.torch_index_url] if args.torch_index_url else []
        pip = [python, "-m", "pip", "install", "--disable-pip-version-check"]
        constraints = constraints_without_torch(REPO / "constraints.txt", work)
        steps += [Step("venv", 20, [sys.executable, "-m", "venv", str(venv)]),
                  Step("install_cuda_torch", 140, pip + [tested_torch(REPO / "constraints.txt"), *index]),
                  Step("install_project", 60, pip + ["-e", str(REPO), *constraints])]
    cli = [python, "-m", "lambert_tutorial"]
    steps.append(Step("environment", 20, [python, "-c", ENVIRONMENT + ("" if args.smoke else REQUIRE_GPU)]))
    steps.append(Step("bench", 90, cli + ["bench", "--device", device, "--preset", preset, "--repeats", str(repeats),
                                           "--only", "matmul_gflops", "lambert", "--out", str(work / "bench.json")]))
    for precision in ("fp32", "bf16"):
        steps.append(Step(f"train_{precision}", 70, cli + [
            "train", "--setting", "multitask", "--model", "lambert", "--seed", "0", "--preset", preset,
            "--steps", str(train_steps), "--device", device, "--precision", precision,
            "--out", str(work / f"train-{precision}")]))
    return steps


def run_step(step: Step, deadline: float, log: Path) -> dict:
    """Run one step within its limit and what is left of the budget; its status, time and output's tail."""
    limit = min(step.limit_s, deadline - time.monotonic())
    record = {"name": step.name, "command": " ".join(step.argv), "limit_s": step.limit_s}
    if limit <= 0:
        return {**record, "status": "skipped: the check's time budget is spent"}
    print(f"gpu_check: {step.name} (at most {limit:.0f} s)", flush=True)
    start = time.monotonic()
    with open(log, "w") as out:  # a process group of its own, so that a step past its limit ends with its children
        proc = subprocess.Popen(step.argv, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})
        try:
            rc = proc.wait(timeout=limit)
            status = "ok" if rc == 0 else f"failed: exit code {rc}"
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            status = f"failed: over its limit of {limit:.0f} s"
    output = log.read_text(errors="replace")
    return {**record, "status": status, "seconds": round(time.monotonic() - start, 1),
            "output_tail": output[-TAIL_CHARS:]}


def training_figures(run: Path) -> dict:
    """Each update's env steps/s, rollout and update seconds, and the machine the run's history names."""
    import csv

    with open(run / "log.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    stretch = json.loads((run / "history.json").read_text())["stretches"][-1]
    return {key: [float(row[key]) for row in rows] for key in ("fps", "rollout_s", "update_s")} | {
        "steps": int(rows[-1]["step"]), "device": stretch["device"], "gpu": stretch["gpu"],
        "processor": stretch["processor"], "cpu_count": stretch["cpu_count"], "threads": stretch["threads"]}


def summarize(records: list[dict], work: Path) -> dict:
    """The figures of every step that ran: the environment, bench.json, the training logs."""
    summary: dict = {"steps": records, "ok": all(r["status"] == "ok" for r in records)}
    for record in records:
        if record["status"] != "ok":
            continue
        if record["name"] == "environment":
            summary["environment"] = json.loads(record["output_tail"].strip().splitlines()[-1])
        elif record["name"] == "bench":
            summary["bench"] = json.loads((work / "bench.json").read_text())
        elif record["name"].startswith("train_"):
            precision = record["name"].removeprefix("train_")
            run = work / f"train-{precision}" / "multitask" / "lambert" / "seed0"
            summary.setdefault("train", {})[precision] = training_figures(run)
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="directory for gpu_check.json")
    parser.add_argument("--dry-run", action="store_true", help="list the steps and their limits; run nothing")
    parser.add_argument("--no-install", action="store_true",
                        help="use this Python, which has a CUDA torch and the project installed")
    parser.add_argument("--smoke", action="store_true", help="on CPU with this Python's install, quick preset")
    parser.add_argument("--torch-index-url", help="pip index of the CUDA torch builds (default: pip's own, whose "
                        "Linux x86-64 torch is a CUDA build), e.g. https://download.pytorch.org/whl/cu130")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    started, deadline = time.strftime("%Y-%m-%d %H:%M:%S %Z"), time.monotonic() + BUDGET_S
    with tempfile.TemporaryDirectory(prefix="gpu-check-") as tmp:
        work = Path(tmp)
        steps = plan(args, work)
        if args.dry_run:
            records = [{"name": s.name, "command": " ".join(s.argv), "limit_s": s.limit_s, "status": "planned"}
                       for s in steps]
            summary = {"steps": records, "ok": None}
        else:
            records = []
            for step in steps:
                if any(r["name"] in SETUP and r["status"] != "ok" for r in records):
                    records.append({"name": step.name, "command": " ".join(step.argv), "limit_s": step.limit_s,
                                    "status": "skipped: the setup failed"})
                else:
                    records.append(run_step(step, deadline, work / f"{step.name}.log"))
            summary = summarize(records, work)
    summary = {"check": "lambert-tutorial GPU check", "mode": "dry-run" if args.dry_run else
               "smoke" if args.smoke else "gpu", "started": started, "budget_s": BUDGET_S, **summary}
    path = args.out / "gpu_check.json"
    path.write_text(json.dumps(summary, indent=1) + "\n")
    for record in summary["steps"]:
        took = f" ({record['seconds']} s)" if "seconds" in record else ""
        print(f"  {record['name']:<20} {record['status']}{took}")
    print(f"wrote {path}")
    return 0 if summary["ok"] in (True, None) else 1


if __name__ == "__main__":
    sys.exit(main())
