"""The live explorer alone, served in a browser by Voila: a one-cell notebook that builds the explorer of a sweep's
multitask lamBERT and w/o ML, and the Voila server for it on 127.0.0.1 (`lambert-tutorial explore`)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import nbformat

CELL = """import torch

from lambert_tutorial.figures.explorer import explorer_of_runs

torch.set_num_threads(1)  # one observation at a time: more threads only wait on each other, the more so on a busy CPU
explorer_of_runs({runs!r}, seed={seed}, env_id={env_id!r})"""


def app_notebook(runs: Path, seed: int, env_id: str) -> nbformat.NotebookNode:
    """One code cell: the explorer, the notebook's only output (Voila shows outputs, never code)."""
    notebook = nbformat.v4.new_notebook()
    notebook.cells = [nbformat.v4.new_code_cell(CELL.format(runs=str(Path(runs).resolve()), seed=seed, env_id=env_id))]
    notebook.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    return notebook


def require_voila() -> None:
    """RuntimeError in one line, saying how to install it, where Voila is missing."""
    if importlib.util.find_spec("voila") is None:
        raise RuntimeError("explore needs Voila: pip install -c constraints.txt -e '.[notebooks]'")


def voila_command(notebook: Path, port: int) -> list[str]:
    """Voila serving `notebook` on 127.0.0.1 only, without opening a browser."""
    require_voila()
    return [sys.executable, "-m", "voila", str(notebook), "--no-browser", f"--port={port}", "--Voila.ip=127.0.0.1",
            "--theme=light"]


def serve(runs: Path, seed: int, env_id: str, port: int, directory: Path) -> int:
    """Write the app notebook into `directory` and run Voila on it until it is stopped (Ctrl-C); its exit status."""
    notebook = directory / "explorer.ipynb"
    nbformat.write(app_notebook(runs, seed, env_id), notebook)
    command = voila_command(notebook, port)
    print(f"the explorer of {runs} (seed {seed}) at http://127.0.0.1:{port}/ ; Ctrl-C stops it", flush=True)
    server = subprocess.Popen(command, cwd=directory)
    try:
        return server.wait()
    except KeyboardInterrupt:
        server.terminate()
        server.wait(timeout=15)
        return 0
