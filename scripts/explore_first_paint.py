"""How long `lambert-tutorial explore` takes from its start to the first picture in a browser: it starts the command,
opens the page in Debian's chromium (Playwright) as soon as the port answers, and stops the clock when the first
attention image has loaded. Prints each repeat and the median, with the CPU.

    python3 scripts/explore_first_paint.py --repeats 3
"""

from __future__ import annotations

import argparse
import os
import platform
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers import CHROMIUM, CHROMIUM_ARGS, free_port  # noqa: E402 - the browser test's own chromium and flags


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or "unknown CPU"


def first_paint(chromium: str) -> float:
    from playwright.sync_api import sync_playwright

    port = free_port()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.Popen([sys.executable, "-m", "lambert_tutorial", "explore", f"--port={port}"], cwd=tmp,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            while socket.socket().connect_ex(("127.0.0.1", port)) != 0:
                if proc.poll() is not None:
                    raise SystemExit(f"explore exited with {proc.returncode}")
                time.sleep(0.1)
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
                page = browser.new_page(viewport={"width": 1280, "height": 1400})
                page.goto(f"http://127.0.0.1:{port}/", timeout=120_000)
                page.locator("img.explorer-attention").first.wait_for(state="visible", timeout=120_000)
                page.wait_for_function("document.querySelector('img.explorer-attention').complete")
                seconds = time.perf_counter() - start
                browser.close()
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=15)
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if CHROMIUM is None:
        raise SystemExit("needs Debian's chromium: apt-get install chromium")
    times = [first_paint(CHROMIUM) for _ in range(args.repeats)]
    for k, seconds in enumerate(times, 1):
        print(f"repeat {k}: first paint {seconds:.1f} s")
    print(f"median {statistics.median(times):.1f} s over {len(times)} ({cpu_model()}, {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
