"""The explorer notebook in a real browser: served by Voila, driven by Playwright on Debian's chromium."""

import importlib.util
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "notebooks" / "09_attention_explorer.ipynb"
CHROMIUM = shutil.which("chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
missing = [name for name, ok in [("the chromium package (apt-get install chromium)", CHROMIUM),
                                 ("voila", importlib.util.find_spec("voila")),
                                 ("playwright", importlib.util.find_spec("playwright"))] if not ok]
pytestmark = pytest.mark.skipif(bool(missing), reason=f"browser test needs {', '.join(missing)}")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, proc: subprocess.Popen, log: Path, timeout: float = 90) -> None:
    """Until Voila accepts connections; fail with its log if it exits or takes too long."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"voila exited with {proc.returncode}:\n{log.read_text()[-3000:]}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.5)
    pytest.fail(f"voila did not listen on port {port} within {timeout} s:\n{log.read_text()[-3000:]}")


@pytest.fixture
def voila_url(tmp_path):
    """The explorer notebook served by Voila on 127.0.0.1 in quick mode; stopped (with its kernel) afterwards."""
    port, log = free_port(), tmp_path / "voila.log"
    env = {**os.environ, "LAMBERT_QUICK": "1"}
    cmd = [sys.executable, "-m", "voila", str(NOTEBOOK), "--no-browser", f"--port={port}", "--Voila.ip=127.0.0.1"]
    with open(log, "wb") as out:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        wait_for_port(port, proc, log)
        yield f"http://127.0.0.1:{port}/", log
    finally:
        os.killpg(proc.pid, signal.SIGTERM)  # its own session: Voila and the kernel it started
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=15)


def test_step_slider_changes_the_rendered_explorer_image(voila_url):
    from playwright.sync_api import sync_playwright

    url, log = voila_url
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, timeout=60_000)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1200})
            page.goto(url, timeout=240_000)  # Voila runs the whole notebook before the page is complete
            image = page.locator("img.widget-image").first
            image.wait_for(state="visible", timeout=240_000)
            readout = page.locator(".widget-slider .widget-readout").first
            assert readout.inner_text() == "0", log.read_text()[-2000:]
            src, pixels = image.get_attribute("src"), image.screenshot()
            handle = page.locator(".widget-slider .noUi-handle").first
            handle.focus()
            handle.press("ArrowRight")  # the slider's keyboard step: 0 -> 1
            page.wait_for_function("old => document.querySelector('img.widget-image').src !== old", arg=src,
                                   timeout=60_000)
            assert readout.inner_text() == "1"
            page.get_by_text("step 2/").first.wait_for(timeout=30_000)  # the info line follows the kernel's step
            assert image.screenshot() != pixels
        finally:
            browser.close()
