"""The committed default-mode outputs are current: each notebook that reads results/ prints the fingerprint of what
it read (`notebook.results_fingerprint`), and it must be the fingerprint of what is shipped now; the cheapest such
notebook is executed again in its default mode and gives its committed text outputs."""

import json
import re
from pathlib import Path

import pytest

from lambert_tutorial.notebook import REPO, results_fingerprint

NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))
FINGERPRINT = re.compile(r"^results fingerprint (\w+) of (.+)$", re.M)
EXECUTE = "execute it again in its default mode: jupyter nbconvert --to notebook --execute --inplace"


def stream_text(cell: dict) -> str:
    return "".join("".join(o["text"]) for o in cell.get("outputs", []) if o["output_type"] == "stream")


def committed_text(path: Path) -> list[str]:
    return [stream_text(c) for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_a_notebook_that_read_the_shipped_runs_read_what_is_shipped_now(path):
    text = "\n".join(committed_text(path))
    if "reading the shipped runs" not in text:
        pytest.skip("committed in quick mode: it reads nothing under results/")
    found = FINGERPRINT.findall(text)
    assert found, f"{path.name} read the shipped runs but printed no fingerprint of them; {EXECUTE} {path}"
    for fingerprint, directories in found:
        now = results_fingerprint([REPO / d for d in directories.split(", ")])
        assert fingerprint == now, f"{path.name} was computed from other files of {directories}; {EXECUTE} {path}"


def test_the_fingerprint_changes_with_a_finished_runs_files_and_not_with_a_training_runs(tmp_path, monkeypatch):
    import lambert_tutorial.notebook as notebook
    from lambert_tutorial.config import quick, to_dict
    from lambert_tutorial.runs.directory import RunDir

    monkeypatch.setattr(notebook, "REPO", tmp_path)
    for name, steps in (("finished", 128), ("training", 64)):
        run = RunDir.of(tmp_path / "results", "scratch", name, 0)
        run.path.mkdir(parents=True)
        cfg = quick()
        run.write_config(to_dict(cfg))
        run.log_file.write_text(f"update,step,return_mean\n1,{steps},0.5\n")
    before = results_fingerprint([tmp_path / "results"])
    (tmp_path / "results" / "scratch" / "training" / "seed0" / "log.csv").write_text("update,step,return_mean\n")
    (tmp_path / "results" / "scratch" / "finished" / "seed0" / "checkpoint.pt").write_bytes(b"a resume's state")
    (tmp_path / "results" / "figures").mkdir()  # the docs' figures, drawn again: no notebook reads them
    (tmp_path / "results" / "figures" / "reward_curves.png").write_bytes(b"a figure drawn again")
    assert results_fingerprint([tmp_path / "results"]) == before
    (tmp_path / "results" / "scratch" / "finished" / "seed0" / "log.csv").write_text("update,step,return_mean\n1,128,0.6\n")
    assert results_fingerprint([tmp_path / "results"]) != before


def test_notebook_08_executed_again_in_its_default_mode_prints_its_committed_outputs(monkeypatch):
    """08 reads only evaluations (seconds): what it prints now, from the shipped runs, is what it shows."""
    import nbformat
    from nbclient import NotebookClient

    path = REPO / "notebooks" / "08_reward_per_instruction.ipynb"
    monkeypatch.delenv("LAMBERT_QUICK", raising=False)  # its kernel inherits this process's environment
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    again = [stream_text(c) for c in nb.cells if c.cell_type == "code"]
    assert again == committed_text(path), f"08's outputs are stale; {EXECUTE} {path}"
