"""The live explorer in a real browser: `lambert-tutorial explore` serves it with Voila on the shipped multitask
lamBERT and w/o ML, and Playwright drives it in Debian's chromium."""

import importlib.util
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import CHROMIUM, CHROMIUM_ARGS, free_port

ROOT = Path(__file__).resolve().parents[1]
missing = [name for name, ok in [("the chromium package (apt-get install chromium)", CHROMIUM),
                                 ("voila", importlib.util.find_spec("voila")),
                                 ("playwright", importlib.util.find_spec("playwright"))] if not ok]
pytestmark = pytest.mark.skipif(bool(missing), reason=f"browser test needs {', '.join(missing)}")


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


def other_door_mission(seed: int = 0) -> str:
    """A mission naming another door of GoToDoor's scene `seed` (the explorer's first scene): a replay the env
    rewards."""
    import gymnasium as gym

    from lambert_tutorial.envs import GOTO_DOOR, scene_things

    env = gym.make(GOTO_DOOR)
    obs, _ = env.reset(seed=seed)
    target = obs["mission"].split()[-2]
    color = next(c for c, kind, _ in scene_things(env) if kind == "door" and c != target)
    env.close()
    return f"go to the {color} door"


@pytest.fixture
def voila_url(tmp_path):
    """`lambert-tutorial explore` on 127.0.0.1; stopped (with Voila and its kernel) afterwards."""
    port, log = free_port(), tmp_path / "explore.log"
    cmd = [sys.executable, "-m", "lambert_tutorial", "explore", f"--port={port}"]
    with open(log, "wb") as out:
        proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        wait_for_port(port, proc, log)
        yield f"http://127.0.0.1:{port}/", log
    finally:
        os.killpg(proc.pid, signal.SIGTERM)  # its own session: the command, Voila and the kernel it started
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=15)


def test_a_typed_instruction_changes_the_actions_and_the_attention_image(voila_url):
    from playwright.sync_api import sync_playwright

    url, log = voila_url
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, timeout=60_000)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 1400})
            page.goto(url, timeout=240_000)  # Voila runs the app's one cell before the page is complete
            image = page.locator("img.explorer-attention").first
            image.wait_for(state="visible", timeout=240_000)
            page.wait_for_function("[...document.querySelectorAll('img.explorer-attention')].every(i => i.complete)")
            # no panel clipped at 1280 px: nothing wider than the page, every picture whole inside it
            assert page.evaluate("document.documentElement.scrollWidth") <= 1280
            for box in (page.locator(f"img.explorer-{name}").nth(k).bounding_box()
                        for name in ("attention", "policy") for k in range(2)):
                assert box["x"] >= 0 and box["x"] + box["width"] <= 1280, box
            actions = page.locator(".explorer-header code.episode-actions").first
            message = page.locator(".explorer-message").first

            # the step slider: the kernel redraws the attention of the next step
            readout = page.locator(".widget-slider .widget-readout").first
            assert readout.inner_text() == "0", log.read_text()[-2000:]
            src, pixels = image.get_attribute("src"), image.screenshot()
            handle = page.locator(".widget-slider .noUi-handle").first
            handle.focus()
            handle.press("ArrowRight")  # the slider's keyboard step: 0 -> 1
            page.wait_for_function("old => document.querySelector('img.explorer-attention').src !== old", arg=src,
                                   timeout=60_000)
            assert readout.inner_text() == "1"
            page.get_by_text("step 2/").first.wait_for(timeout=30_000)  # the info line follows the kernel's step
            assert image.screenshot() != pixels

            # a word outside the vocabulary: named in one line, nothing replayed
            instruction = page.locator(".explorer-instruction input")
            before, src = actions.inner_text(), image.get_attribute("src")
            instruction.fill("go to the pink door")
            page.locator("button.explorer-replay").click()
            page.get_by_text("unknown word 'pink'").wait_for(timeout=60_000)
            assert "nothing replayed" in message.inner_text()
            assert actions.inner_text() == before and image.get_attribute("src") == src

            # another door of the scene: both agents replay the same scene under it, and the trained one goes there
            mission = other_door_mission()
            instruction.fill(mission)
            page.locator("button.explorer-replay").click()
            page.get_by_text("replayed scene").wait_for(timeout=120_000)  # sent after the new pictures
            assert mission in message.inner_text() and "the reward follows it" in message.inner_text()
            assert actions.inner_text() != before, f"the actions stayed {before!r}"
            assert image.get_attribute("src") != src and image.screenshot() != pixels
            assert mission in page.locator(".explorer-header").first.inner_text()
        finally:
            browser.close()
