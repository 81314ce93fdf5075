"""The package's layout: the paper's core flat at the top, the machinery in subpackages above it, every import
pointing down the layers and no cycle. The layers, lowest first, are the architecture a newcomer reads."""

import ast
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "lambert_tutorial"
CORE = {"envs", "tokenizer", "masking", "bert", "agents", "config", "runtime", "rollout", "ppo", "health", "evaluate",
        "grounding", "intervals", "windows"}
LAYERS = [  # a module may import its own layer and the ones before it
    CORE,
    {"runs"},  # the run directory, training one run, sweeps, tuning
    {"policy"},  # a run's agent acting on raw observations
    {"analysis"},  # runs read back: curves, compare, claims
    {"figures"},  # everything drawn
    {"bench"},
    {"notebook"},  # what the notebooks share
    {"cli", "__main__", "__init__"},  # the command line and the package's face
]


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" and len(parts) > 1 else parts)


def imports_of(path: Path) -> set[str]:
    """The package modules `path` imports, at its top or inside a function (a lazy import is an arrow too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("lambert_tutorial"):
            base = node.module.removeprefix("lambert_tutorial").lstrip(".")
            found |= {f"{base}.{a.name}".strip(".") if (PACKAGE / base.replace(".", "/") / f"{a.name}.py").exists()
                      else base for a in node.names}
        elif isinstance(node, ast.Import):
            found |= {a.name.removeprefix("lambert_tutorial.") for a in node.names
                      if a.name.startswith("lambert_tutorial.")}
    return found - {""}


def layer_of(module: str) -> int:
    top = module.split(".")[0]
    (layer,) = [i for i, members in enumerate(LAYERS) if top in members]
    return layer


GRAPH = {module_name(p): imports_of(p) for p in PACKAGE.rglob("*.py")}


def test_every_module_has_a_layer_and_the_core_is_the_flat_top_folder():
    for module in GRAPH:
        layer_of(module)  # raises for a module no layer names
    assert {m for m in GRAPH if "." not in m and layer_of(m) == 0} == CORE
    assert all((PACKAGE / f"{m}.py").is_file() for m in CORE)


def test_every_import_points_down_the_layers_and_the_core_imports_no_subpackage():
    upward = [(m, i) for m, targets in GRAPH.items() for i in targets if layer_of(i) > layer_of(m)]
    assert upward == []
    assert all("." not in i for m, targets in GRAPH.items() if layer_of(m) == 0 for i in targets)


def test_the_import_graph_has_no_cycle():
    graph = {m: {i for i in targets if i in GRAPH and i != m} for m, targets in GRAPH.items()}
    try:
        order = list(TopologicalSorter(graph).static_order())
    except CycleError as e:
        raise AssertionError(f"import cycle: {e.args[1]}") from None
    assert order.index("runs.train") > order.index("ppo") > order.index("agents")  # Algorithm 1 sits on the model


def test_no_file_of_the_package_is_ignored_by_git():
    """A module git ignores passes here and is missing from every clone (the user's runs/ and figures/ folders are
    ignored at the top only, not lambert_tutorial/runs/ or lambert_tutorial/figures/)."""
    import shutil
    import subprocess

    import pytest

    if shutil.which("git") is None or not (PACKAGE.parent / ".git").exists():
        pytest.skip("not a git checkout: nothing for git to ignore")
    files = [str(p.relative_to(PACKAGE.parent)) for p in PACKAGE.rglob("*.py")]
    ignored = subprocess.run(["git", "check-ignore", *files], cwd=PACKAGE.parent, capture_output=True, text=True)
    assert ignored.stdout.split() == []
