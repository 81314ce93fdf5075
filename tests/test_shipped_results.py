"""The runs this project ships in results/small: every run of the small sweep, finished, in the layout readers use."""
import json
from pathlib import Path

import pytest
import torch

from lambert_tutorial.config import MODELS, from_dict, preset_config
from lambert_tutorial.experiments import run_dir
from lambert_tutorial.results import read_curve
from lambert_tutorial.runlog import read_config
from lambert_tutorial.sweep import SEEDS, SWEEP_ORDER

SHIPPED = Path(__file__).resolve().parents[1] / "results" / "small"
JOBS = [(setting, model, seed) for setting in SWEEP_ORDER for model in MODELS for seed in SEEDS]
RUNS = [str(run_dir(SHIPPED, *job).relative_to(SHIPPED)) for job in JOBS]


def test_the_sweep_ships_all_27_runs_and_indexes_each_with_its_machine_torch_device_time_and_command():
    index = json.loads((SHIPPED / "runs.json").read_text())["runs"]
    assert len(RUNS) == 27 and set(index) == set(RUNS)
    for name, entry in index.items():
        assert entry["wall_h"] > 0 and entry["stretches"], name
        for stretch in entry["stretches"]:
            assert stretch["processor"] and stretch["cpu_count"] >= 1 and stretch["torch"] and stretch["device"]
            assert stretch["command"].startswith("lambert-tutorial "), name


@pytest.mark.parametrize("setting, model, seed", JOBS, ids=RUNS)
def test_each_shipped_run_is_finished_evaluated_and_keeps_only_its_final_weights(setting, model, seed):
    run = run_dir(SHIPPED, setting, model, seed)
    cfg = from_dict(read_config(run))
    planned = preset_config("small", setting, model, seed)
    assert (cfg.setting, cfg.model.name, cfg.seed, cfg.total_steps) == (setting, model, seed, planned.total_steps)
    assert read_curve(run)[0][-1] == planned.total_steps  # log.csv: trained to the end of its budget
    evaluation = json.loads((run / "per_mission.json").read_text())
    assert evaluation["episodes"] >= 1000 and "counterfactual_mean" in evaluation
    assert all("counterfactual" in task and "gap" in task for task in evaluation["per_task"].values())
    assert not (run / "checkpoint.pt").exists()  # optimizer, RNG and env state removed once finished
    weights = torch.load(run / "weights.pt", weights_only=True)  # the agent's state dict and where it stopped
    assert set(weights) == {"agent", "update", "step", "complete", "wall_s"}
    assert weights["complete"] and weights["step"] == planned.total_steps
    assert weights["agent"] and all(isinstance(v, torch.Tensor) for v in weights["agent"].values())


def test_the_shipped_results_stay_under_40_mb():
    size = sum(f.stat().st_size for f in SHIPPED.parent.rglob("*") if f.is_file())
    assert size < 40 * 2**20, f"results/ is {size / 2**20:.1f} MB"


def test_the_readmes_claims_table_is_what_claims_prints_for_the_shipped_runs():
    from lambert_tutorial.claims import claims_table

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    shown = readme.split("<!-- claims table -->\n", 1)[1].split("\n\n", 1)[0].splitlines()
    assert shown == claims_table(Path(__file__).resolve().parents[1] / "results" / "small")
