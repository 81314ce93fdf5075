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


@pytest.fixture(scope="module")
def served(site):
    """The built site on 127.0.0.1, as a reader's browser gets it."""
    import functools
    import http.server
    import threading

    from helpers import free_port

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):  # no line per request in the test's output
            pass

    port = free_port()
    handler = functools.partial(Quiet, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", port), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{port}/"
    server.shutdown()


def test_in_a_browser_every_page_loads_with_its_images_and_no_link_answers_404(site, served):
    import importlib.util

    from helpers import CHROMIUM, CHROMIUM_ARGS

    if not CHROMIUM or not importlib.util.find_spec("playwright"):
        pytest.skip("needs Debian's chromium (apt-get install chromium) and playwright")
    from playwright.sync_api import sync_playwright

    failed, blank, checked = [], [], set()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, timeout=60_000)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.on("response", lambda r: failed.append(r.url) if r.url.startswith(served) and r.status >= 400 else None)
            page.goto(served + "index.html")
            page.wait_for_url(served + "site/index.html", timeout=30_000)  # the top of the site leads to the start
            for html in sorted(pages(site)):
                if html.relative_to(site).as_posix() in ("index.html", "genindex.html", "search.html"):
                    continue
                page.goto(served + html.relative_to(site).as_posix(), wait_until="load")
                blank += [f"{html.name}: {src}" for src in page.eval_on_selector_all(
                    "img", "imgs => imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src)")]
                links = page.eval_on_selector_all("a[href]", "as => as.map(a => a.href)")
                for link in {u.split("#")[0] for u in links if u.startswith(served)} - checked:  # the nav: once
                    checked.add(link)
                    if page.request.get(link).status >= 400:
                        failed.append(link)
            page.goto(served + "search.html?q=mask", wait_until="load")
            page.wait_for_selector("#search-results li", timeout=30_000)
            found = page.locator("#search-results li").count()
        finally:
            browser.close()
    assert not failed, sorted(set(failed))[:20]
    assert not blank, blank[:20]
    assert found >= 3  # the mask loss is on several pages
