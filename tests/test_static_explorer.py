"""The explorer with no Python behind it: its committed data file is within its budget and is what the library
records from the shipped runs, and its page, in Chromium, follows the reader's choices and draws the recorded
numbers."""

import base64
import functools
import http.server
import importlib.util
import json
import threading
from pathlib import Path

import numpy as np
import pytest
from helpers import CHROMIUM, CHROMIUM_ARGS

from lambert_tutorial.figures.recording import load_named_agent, record_episode
from lambert_tutorial.figures.static_explorer import (DATA_FILE, FIXED_POINT, MODELS, SIZE_BUDGET, cls_attention,
                                                      scene_missions)

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "site" / "_extra" / "explorer"
SHIPPED = ROOT / "results" / "small" / "multitask"
COMMAND = "lambert-tutorial export-explorer --out site/_extra/explorer"


@functools.cache
def data() -> dict:
    return json.loads((PAGE / DATA_FILE).read_text())


def attention_of(episode: dict) -> np.ndarray:
    return np.frombuffer(base64.b64decode(episode["attention"]), dtype="<u2") / FIXED_POINT


def test_the_data_file_is_within_its_budget_and_holds_every_scene_under_every_mission():
    assert (PAGE / DATA_FILE).stat().st_size <= SIZE_BUDGET
    found = data()
    assert [m["label"] for m in found["models"]] == ["lamBERT (prop.)", "lamBERT (w/o ML)"]
    assert all(m["trained"] for m in found["models"]), f"made from untrained runs; {COMMAND}"
    assert {s["task"] for s in found["scenes"]} == {"MiniGrid-GoToDoor-5x5-v0", "MiniGrid-Fetch-5x5-N2-v0"}
    assert len(found["scenes"]) == 12
    for scene in found["scenes"]:
        assert scene_missions(scene["task"], scene["seed"]) == (scene["mission"], scene["missions"])
        for episodes in scene["played"].values():
            assert [e["mission"] for e in episodes] == scene["missions"]
            for e in episodes:
                steps = len(e["actions"])
                words = len(e["mission"].split())
                assert len(e["frames"]) == len(e["probs"]) == len(e["values"]) == steps
                assert attention_of(e).size == steps * found["layers"] * found["heads"] * (98 + words)


@pytest.mark.parametrize("scene_index, mission_index", [(0, 1), (7, 1)])
def test_the_recorded_numbers_are_the_librarys_on_the_first_step(scene_index, mission_index):
    """The shipped networks, played again on a scene under a mission: the first step's pi, V and [CLS] attention
    are the file's (to its rounding: 5 decimals, and 16-bit fixed point for the weights)."""
    scene = data()["scenes"][scene_index]
    mission = scene["missions"][mission_index]
    for model, label in zip(MODELS, ("lamBERT (prop.)", "lamBERT (w/o ML)")):
        named = load_named_agent(SHIPPED / model / "seed0", model)
        rec = record_episode(named.agent, named.tokenizer, scene["task"], scene["seed"], mission=scene["mission"],
                             instruction=None if mission == scene["mission"] else mission, max_steps=1, greedy=False)
        episode = scene["played"][label][mission_index]
        np.testing.assert_allclose(episode["probs"][0], rec.probs[0], atol=1e-5)
        assert episode["values"][0] == pytest.approx(float(rec.values[0]), abs=1e-5)
        first = attention_of(episode)[:cls_attention(rec)[0].size]
        np.testing.assert_allclose(first, cls_attention(rec)[0].ravel(), atol=1e-5)


browser_missing = [n for n, ok in [("chromium", CHROMIUM), ("playwright", importlib.util.find_spec("playwright"))]
                   if not ok]


@pytest.fixture
def page_url():
    """The page's directory on a plain static file server on 127.0.0.1: no Python computes anything for it."""
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(PAGE))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/index.html"
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.skipif(bool(browser_missing), reason=f"needs {', '.join(browser_missing)}")
def test_the_page_follows_the_mission_and_the_step_and_draws_the_recorded_numbers(page_url):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, timeout=60_000)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 1000})
            errors = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(page_url)
            page.wait_for_selector("body[data-ready='1']", timeout=60_000)
            assert page.evaluate("document.documentElement.scrollWidth") <= 1280  # nothing clipped at 1280 px

            state = page.evaluate("window.explorer.state()")
            scene = data()["scenes"][0]
            for shown, label in zip(state, ("lamBERT (prop.)", "lamBERT (w/o ML)")):
                episode = scene["played"][label][0]
                assert shown["probs"] == episode["probs"][0] and shown["value"] == episode["values"][0]
                heads = attention_of(episode)[:data()["layers"] * data()["heads"] * (98 + 5)].reshape(
                    data()["layers"], data()["heads"], -1)
                np.testing.assert_allclose(shown["type"], heads[1, :, :49].mean(0), atol=1e-12)  # layer 2, mean

            actions = page.locator("code.episode-actions").first
            before = actions.inner_text()
            page.select_option("#mission", "1")  # another door of the scene
            assert actions.inner_text() != before
            assert page.evaluate("window.explorer.state()")[0]["mission"] == scene["missions"][1]

            type_map = page.locator("canvas.attention-type").first
            pixels = type_map.evaluate("c => c.toDataURL()")
            page.locator("#step").fill("2")
            page.locator("#step").dispatch_event("input")
            assert page.evaluate("window.explorer.state()")[0]["step"] == 2
            assert page.locator("canvas.attention-type").first.evaluate("c => c.toDataURL()") != pixels
            page.select_option("#head", "2")  # head 3 alone
            assert page.evaluate("window.explorer.state()")[0]["head"] == 2
            assert not errors, errors
        finally:
            browser.close()
