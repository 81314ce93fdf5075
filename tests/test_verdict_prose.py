"""Sentences about verdicts say what `claims` says: each is tagged `<!-- claim KEY on ROOT -->` and its first bold
words are the verdict `claims --runs ROOT` gives that row, and no bold verdict stands untagged, in the README, the
docs and the notebooks' text."""

import functools
import json
import re
from pathlib import Path

import pytest

from lambert_tutorial.analysis.claims import CLAIM_KEYS, FAILS, HOLDS, LEVEL, UNTESTED, all_claims

REPO = Path(__file__).resolve().parents[1]
TAG = re.compile(r"<!--\s+claim\s+(\S+)\s+on\s+(\S+)\s+-->")  # a line may break inside it
BOLD = re.compile(r"\*\*(.+?)\*\*", re.S)
# bold words that state a verdict: "level ...", or '"the claim": does not hold'
STATES_A_VERDICT = re.compile(rf"(^|:\s)({'|'.join((HOLDS, FAILS, LEVEL, UNTESTED))})\b", re.I)


def texts() -> dict[str, str]:
    """name -> prose: the README, each docs page, each notebook's markdown cells (tables left out)."""
    found = {"README.md": (REPO / "README.md").read_text()}
    found |= {f"docs/{p.name}": p.read_text() for p in sorted((REPO / "docs").glob("*.md"))}
    for nb in sorted((REPO / "notebooks").glob("*.ipynb")):
        cells = json.loads(nb.read_text())["cells"]
        found[f"notebooks/{nb.name}"] = "\n\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
    return {name: "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("|"))
            for name, text in found.items()}


@functools.cache
def verdicts(root: str) -> dict[str, str]:
    return {c.key: c.verdict_text for c in all_claims(REPO / root)}


def tagged(text: str):
    """(key, root, the first bold words after the tag, where) of every tag."""
    for tag in TAG.finditer(text):
        bold = BOLD.search(text, tag.end())
        yield tag[1], tag[2], " ".join(bold[1].split()) if bold else None, bold.start() if bold else None


PROSE = texts()


@pytest.mark.parametrize("name", list(PROSE))
def test_every_tagged_sentence_states_the_verdict_claims_gives(name):
    for key, root, said, _ in tagged(PROSE[name]):
        assert key in CLAIM_KEYS, f"{name}: no claim {key!r}"
        assert said == verdicts(root)[key], f"{name}: {key} on {root} says {said!r}, claims: {verdicts(root)[key]!r}"


@pytest.mark.parametrize("name", list(PROSE))
def test_no_bold_verdict_stands_without_its_tag(name):
    text = PROSE[name]
    vouched = {where for *_, where in tagged(text)}
    loose = [bold[1] for bold in BOLD.finditer(text) if bold.start() not in vouched and STATES_A_VERDICT.search(bold[1])]
    assert not loose, f"{name}: bold verdicts with no <!-- claim KEY on ROOT --> before them: {loose}"


def test_the_readme_states_the_mask_loss_verdict_of_each_setting():
    keys = {key for key, root, *_ in tagged(PROSE["README.md"]) if root == "results/small"}
    assert {"mask-loss-scratch", "mask-loss-multitask", "mask-loss-transfer"} <= keys


# the robustness measurement's figures in prose: `<!-- robustness failed MODEL in ROOT[,ROOT...] -->` before the
# bold "k of n [low, high]" that `robustness` gives that model's runs there, `<!-- robustness failed in
# ROOT,ROOT... -->` before the bold discordant pairs and McNemar p of those directories together ("collapsed" for
# collapse alone; scratch runs, docs/robustness.md)
ROBUSTNESS_TAG = re.compile(r"<!--\s+robustness\s+(failed|collapsed)\s+(?:(\S+)\s+)?in\s+(\S+)\s+-->")


@functools.cache
def failures(root: str):
    from lambert_tutorial.analysis.robustness import outcomes

    return outcomes(REPO / root, "scratch")


@pytest.mark.parametrize("name", list(PROSE))
def test_every_robustness_figure_in_prose_is_what_robustness_gives(name):
    from lambert_tutorial.analysis.robustness import paired_test, rate

    for tag in ROBUSTNESS_TAG.finditer(PROSE[name]):
        bold = BOLD.search(PROSE[name], tag.end())
        said = " ".join(bold[1].split())
        counted, model, roots = tag[1], tag[2], tag[3].split(",")
        if model:  # several directories: their runs together
            runs = [run for root in roots for run in failures(root)[model]]
            assert said == rate(runs, counted), f"{name}: {model} in {roots} says {said!r}"
        else:
            assert said == paired_test({r: failures(r) for r in roots}, counted), f"{name}: {roots} say {said!r}"


DETECTABLE_TAG = re.compile(r"<!--\s+robustness\s+detectable\s+over\s+(\d+)\s+pairs\s+-->")


@pytest.mark.parametrize("name", list(PROSE))
def test_every_detectable_failure_rate_in_prose_is_what_the_exact_test_gives(name):
    from lambert_tutorial.analysis.robustness import detectable_failure_rate

    for tag in DETECTABLE_TAG.finditer(PROSE[name]):
        said = BOLD.search(PROSE[name], tag.end())[1]
        assert said == f"{detectable_failure_rate(int(tag[1])):.2f}", f"{name}: over {tag[1]} pairs says {said!r}"
