"""The course's website builds with no warning (site/conf.py, warnings as errors) from the committed notebooks and
docs: a page per notebook and docs page, a CLI reference with every subcommand, every image and internal link of
every page present, and a search index that knows the mask loss."""

import re
import subprocess
import sys
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    built = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "-c", "site",
                            ".", str(out), "-d", str(out / ".doctrees")], cwd=REPO, capture_output=True, text=True)
    assert built.returncode == 0, built.stderr
    return out


def pages(site: Path) -> list[Path]:
    return [p for p in site.rglob("*.html") if "_static" not in p.parts and ".doctrees" not in p.parts]


def test_every_notebook_and_docs_page_is_a_page_of_the_site(site):
    for notebook in (REPO / "notebooks").glob("*.ipynb"):
        assert (site / "notebooks" / f"{notebook.stem}.html").exists(), notebook.name
    for doc in (REPO / "docs").glob("*.md"):
        assert (site / "docs" / f"{doc.stem}.html").exists(), doc.name
    assert (site / "README.html").exists() and (site / "index.html").exists()


def test_the_cli_reference_is_generated_from_the_parser_with_every_subcommand(site):
    from lambert_tutorial.cli.parser import build_parser

    (commands,) = [a.choices for a in build_parser()._actions if isinstance(a.choices, dict)]
    text = (site / "site" / "cli.html").read_text()
    assert all(f">{name}<" in text or f"lambert-tutorial {name}" in text for name in commands), commands


def test_every_image_and_internal_link_of_every_page_is_there(site):
    missing = []
    for page in pages(site):
        html = page.read_text()
        for attr, target in re.findall(r'\b(src|href)="([^"#?][^"]*)"', html):
            url = urlparse(target)
            if url.scheme or url.netloc or target.startswith("mailto:"):
                continue
            if not (page.parent / unquote(url.path)).resolve().exists():
                missing.append(f"{page.relative_to(site)}: {attr}={target}")
    assert not missing, missing[:20]
    notebook_images = re.findall(r'<img[^>]+src="([^"]+)"', (site / "notebooks" / "10_results.html").read_text())
    assert len(notebook_images) >= 3  # the committed figures come with the page


def test_the_search_index_knows_the_mask_loss(site):
    index = (site / "searchindex.js").read_text()
    assert '"mask"' in index and '"lambert"' in index.lower()
