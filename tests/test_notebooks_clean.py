"""Every committed notebook is executed top to bottom, holds no widget state, and follows the notebook habits."""

import json
import os
import pwd
import re
from pathlib import Path

import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(p for p in NOTEBOOK_DIR.rglob("*.ipynb") if ".ipynb_checkpoints" not in p.parts)
IDS = [p.relative_to(NOTEBOOK_DIR).as_posix() for p in NOTEBOOKS]
READS_QUICK = re.compile(r"""os\.environ\.get\(\s*["']LAMBERT_QUICK["']|from lambert_tutorial\.notebook import parameters""")
ASSERT_LINE = re.compile(r"^\s*assert\b", re.MULTILINE)
EXECUTE = "execute it top to bottom: LAMBERT_QUICK=1 jupyter nbconvert --to notebook --execute --inplace"


def cells_of_type(path: Path, cell_type: str) -> list[dict]:
    return [c for c in json.loads(path.read_text(encoding="utf-8"))["cells"] if c["cell_type"] == cell_type]


def code_cells(path: Path) -> list[dict]:
    return cells_of_type(path, "code")


def source(cell: dict) -> str:
    return cell["source"] if isinstance(cell["source"], str) else "".join(cell["source"])


def test_there_are_notebooks():
    assert NOTEBOOKS, f"no notebooks under {NOTEBOOK_DIR}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_executed_top_to_bottom(path):
    counts = [c.get("execution_count") for c in code_cells(path)]
    assert None not in counts, f"code cell {counts.index(None) + 1} of {path.name} was not run (or is empty); {EXECUTE}"
    assert counts == list(range(1, len(counts) + 1)), f"{path.name} execution counts {counts}; {EXECUTE}"
    errors = [i + 1 for i, c in enumerate(code_cells(path)) if any(o["output_type"] == "error" for o in c["outputs"])]
    assert not errors, f"code cells {errors} of {path.name} ended in an error"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_no_widget_state(path):
    notebook = json.loads(path.read_text(encoding="utf-8"))
    assert "widgets" not in notebook.get("metadata", {}), f"{path.name} stores widget state; run pre-commit (nbstripout)"
    cells = [i for i, c in enumerate(notebook["cells"]) if "widgets" in c.get("metadata", {})]
    assert not cells, f"cells {cells} of {path.name} store widget state"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_first_code_cell_reads_quick_flag(path):
    cells = code_cells(path)
    assert cells and READS_QUICK.search(source(cells[0])), \
        f'the first code cell of {path.name} must read LAMBERT_QUICK (directly or through notebook.parameters)'


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_no_notebook_reads_or_writes_runs_of_its_own_choosing(path):
    # run directories come from notebook.parameters(): a temporary one in quick mode, never results/ or runs/
    hard_coded = [i + 1 for i, c in enumerate(code_cells(path)) if re.search(r"""["']\.\./(runs|results)""", source(c))]
    assert not hard_coded, f"code cells {hard_coded} of {path.name} name ../runs or ../results themselves"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_outputs_name_no_directory_of_the_machine_that_ran_them(path):
    # a reader's checkout is elsewhere: outputs name runs relative to the repository (or to a temporary P.runs)
    real_home = Path(pwd.getpwuid(os.getuid()).pw_dir)  # the tests' own HOME is a temporary one (conftest.py)
    machine_paths = re.compile("|".join(re.escape(str(d)) for d in {Path("/tmp"), NOTEBOOK_DIR.parent, real_home}))
    texts = [(i + 1, "".join(o.get("text", "")) + json.dumps(o.get("data", {}).get("text/plain", "")))
             for i, c in enumerate(code_cells(path)) for o in c["outputs"]]
    found = [i for i, text in texts if machine_paths.search(text)]
    assert not found, f"outputs of code cells {found} of {path.name} name a directory of the machine that ran them"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_has_asserts(path):
    assert any(ASSERT_LINE.search(source(c)) for c in code_cells(path)), \
        f"{path.name} has no assert: under pytest --nbval-lax its asserts are its test"


def test_no_function_is_defined_in_two_notebooks():
    """What notebooks share lives in lambert_tutorial/notebook.py, not in copies."""
    defined: dict[str, list[str]] = {}
    for path in NOTEBOOKS:
        for name in {m for c in code_cells(path) for m in re.findall(r"^\s*def (\w+)\(", source(c), flags=re.M)}:
            defined.setdefault(name, []).append(path.name)
    assert {n: p for n, p in defined.items() if len(p) > 1} == {}


def markdown_cells(path: Path) -> list[str]:
    return [source(c) for c in cells_of_type(path, "markdown")]


SENTENCE_END = re.compile(r"(?<=[.!?])\s+(?=[A-Z*`\"(])")  # "Fig. 5" and "sec. 3.2" do not end a sentence
PROSE_WORDS = 2_500  # a notebook is a lesson, not a lab log: longer records belong in docs/
WORD = re.compile(r"[A-Za-z0-9_']+")
NOT_PROSE = (re.compile(r"```.*?```", re.S), re.compile(r"\$\$.*?\$\$", re.S), re.compile(r"\$[^$\n]+\$"),
             re.compile(r"<[^>]+>"))  # code in a solution, display and inline math, HTML tags


def prose_words(markdown: str) -> int:
    for pattern in NOT_PROSE:
        markdown = pattern.sub(" ", markdown)
    return len(WORD.findall(markdown))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_every_notebook_opens_with_its_goal_and_one_line_of_run_time(path):
    """The first cell: the title, the goal in at most three sentences, what it builds on, and one line of run time
    (the machines and every mode's times live in 00's table)."""
    title, goal, *rest = markdown_cells(path)[0].split("\n\n")
    assert title.startswith("# ") and len(rest) == 1, f"{path.name}: title, goal, then builds-on and run time"
    sentences = SENTENCE_END.split(" ".join(goal.split()))
    assert 1 <= len(sentences) <= 3, f"{path.name}: the goal takes {len(sentences)} sentences: {sentences}"
    builds, run_time = rest[0].split("\n**Run time:**")
    assert builds.startswith("**Builds on:**"), path.name
    run_time = " ".join(run_time.split())
    assert "quick mode" in run_time and "default" in run_time and len(run_time) <= 200, (path.name, run_time)


def test_prose_words_leave_out_code_math_and_tags():
    assert prose_words("Two words $x^2$ and\n```python\nprint(1)\n```\n<b>bold</b> $$L = 1$$") == 4


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_no_notebook_has_more_prose_than_a_lesson(path):
    words = sum(prose_words(cell) for cell in markdown_cells(path))
    assert words <= PROSE_WORDS, f"{path.name} has {words:,} words of prose (at most {PROSE_WORDS:,})"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_every_notebook_is_a_lesson_with_a_summary_exercises_and_a_next_step(path):
    cells = markdown_cells(path)
    assert any(c.startswith("## Summary") for c in cells), f"{path.name} has no '## Summary' cell"
    exercises = next((c for c in cells if c.startswith("## Exercises")), "")
    count = len(re.findall(r"^\*\*\d+\.", exercises, flags=re.M))
    assert 3 <= count <= 5, f"{path.name} has {count} numbered exercises, not 3 to 5"
    assert exercises.count("*Hint:*") == count, f"not every exercise of {path.name} has a hint"
    assert exercises.count("<summary>Solution</summary>") == count, f"not every exercise of {path.name} has a solution"
    following = NOTEBOOKS[(NOTEBOOKS.index(path) + 1) % len(NOTEBOOKS)].name
    assert f"]({following})" in cells[-1], f"the last cell of {path.name} does not link to {following}"


def test_the_overview_holds_the_table_of_times():
    table = next(c for c in markdown_cells(NOTEBOOKS[0]) if c.startswith("## How long each notebook takes"))
    assert "| notebook | quick mode | default (shipped results) | train yourself, 2 cores | train yourself, GPU |" in table
    assert all(f"| {p.stem} |" in table for p in NOTEBOOKS), "a notebook is missing from the table of times"
