"""The README, docs/ and the notebooks refer to sections that exist."""

import json
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# "README's *Results*", "(README, *Presets*)", "(see *Performance*)", "in *Does lamBERT read its instruction?*",
# "the *Results* section", "*How long each notebook takes* below", "section *A layer, then the encoder*"
REFERENCE = re.compile(r"README(?:'s|,) \*([^*]+)\*|\(see \*([^*]+)\*\)|\bin \*([A-Z][^*]+)\*|\*([A-Z][^*]+)\* "
                       r"(?:section|below|above)\b|\bsection \*([^*]+)\*")


def texts() -> dict[str, str]:
    """Every markdown text: README, docs/*.md and each notebook's markdown cells."""
    found = {str(p.relative_to(REPO)): p.read_text() for p in [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]}
    for nb in sorted((REPO / "notebooks").glob("*.ipynb")):
        cells = json.loads(nb.read_text())["cells"]
        found[str(nb.relative_to(REPO))] = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
    return found


def headings(text: str) -> set[str]:
    """Each heading, and its part before a colon ("98 vision tokens: a type map .." is also "98 vision tokens")."""
    titles = {re.sub(r"[`*]", "", h).strip() for h in re.findall(r"^#+ (.+)$", text, flags=re.M)}
    return titles | {t.split(":")[0] for t in titles}


def test_every_section_referred_to_exists():
    docs = texts()
    readme = headings(docs["README.md"])
    missing = []
    for name, text in docs.items():
        for match in REFERENCE.finditer(text.replace("\n", " ")):
            title = next(g for g in match.groups() if g)
            own = readme if match.group(1) else readme | headings(text)  # "README's X" must be in the README
            if title not in own:
                missing.append(f"{name}: *{title}*")
    assert not missing, f"sections referred to but missing: {missing}"


def test_the_reference_pattern_finds_what_it_should():
    text = "see the README's *Results* and (see *Performance*), the *Presets* section, and section *A, then B*."
    assert [next(g for g in m.groups() if g) for m in REFERENCE.finditer(text)] == [
        "Results", "Performance", "Presets", "A, then B"]


def test_the_readme_is_a_front_door_and_every_page_it_names_exists():
    """At most 200 lines; the three commands CI and a new user run; each docs page it links to exists, and every
    docs page is linked from it."""
    readme = (REPO / "README.md").read_text()
    assert len(readme.splitlines()) <= 200
    for marker in ("<!-- main command -->", "<!-- test command -->", "<!-- site command -->"):
        assert marker in readme, marker
    linked = set(re.findall(r"\]\((docs/[\w-]+\.md)\)", readme))
    assert all((REPO / page).is_file() for page in linked), linked
    assert {f"docs/{p.name}" for p in (REPO / "docs").glob("*.md")} <= linked
