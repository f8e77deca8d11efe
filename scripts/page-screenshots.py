#!/usr/bin/env python3
"""Screenshots of the operator's page for docs/ (docs/page-planning.png, docs/page-done.png,
docs/page-tablet.png): starts the service on a free loopback port with a throw-away store,
drives Debian's Chromium with Playwright as the browser tests do, plans paper-30 and saves the
page while it plans and when it is done.

    .venv/bin/python scripts/page-screenshots.py [OUTPUT_DIR]
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from playwright.sync_api import expect, sync_playwright

from gcs_planner.net import free_port

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def start_service(store: Path) -> tuple[subprocess.Popen[bytes], str]:
    port = free_port()
    env = {**os.environ, "GCS_PROGRESS_INTERVAL_S": "0", "GCS_WORKER_NICE": "0",
           "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen([sys.executable, "-m", "api", "--port", str(port), "--store",
                                str(store), "--workers", "1"], cwd=ROOT, env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(f"{url}/healthz", timeout=1) as answer:
                if answer.status == 200:
                    return process, url
        except OSError:
            time.sleep(0.2)
    process.kill()
    raise SystemExit("the service did not start")


def shrink(path: Path) -> None:
    """256 colours (Pillow, matplotlib's dependency): a third of the bytes, the same look."""
    from PIL import Image

    with Image.open(path) as image:
        small = image.convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE,
                                              dither=Image.Dither.NONE)
    small.save(path, optimize=True)


def main() -> int:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs"
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    with tempfile.TemporaryDirectory() as tmp:
        process, url = start_service(Path(tmp) / "jobs.sqlite3")
        try:
            with sync_playwright() as driver:
                browser = driver.chromium.launch(executable_path=chromium, args=ARGS)
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.goto(f"{url}/#scenario=paper-30")
                page.locator("#map[data-terrain]").wait_for(timeout=60_000)
                # a longer run than the file's, so that the page is caught while it plans
                for field, value in (("generations", "2000"), ("population", "100")):
                    box = page.locator(f"input[data-pointer='/planner/{field}']")
                    box.fill(value)
                    box.press("Tab")
                page.click("#plan-button")
                expect(page.locator("#progress-count")).to_have_attribute(
                    "data-count", re.compile(r"^([2-9][0-9]|[1-9][0-9]{2,})$"), timeout=60_000)
                page.wait_for_timeout(400)  # the profile of the path drawn last
                page.screenshot(path=str(out / "page-planning.png"))
                if page.locator("#cancel-button").is_enabled():
                    page.click("#cancel-button")
                expect(page.locator("body")).to_have_attribute("data-job", re.compile("^done-"),
                                                               timeout=60_000)
                # the file's own run, to the end
                page.goto(f"{url}/#scenario=paper-30")
                page.reload()
                page.locator("#map[data-terrain]").wait_for(timeout=60_000)
                page.click("#plan-button")
                expect(page.locator("body")).to_have_attribute("data-job", "done-succeeded",
                                                               timeout=90_000)
                page.locator("#profile-svg polyline.profile-path").wait_for()
                page.wait_for_timeout(400)
                page.screenshot(path=str(out / "page-done.png"))
                page.set_viewport_size({"width": 800, "height": 1280})  # a 10-inch tablet
                page.wait_for_timeout(600)
                page.screenshot(path=str(out / "page-tablet.png"))
                browser.close()
        finally:
            process.terminate()
            process.wait(20)
    for name in ("page-planning.png", "page-done.png", "page-tablet.png"):
        shrink(out / name)
    print(f"wrote {out / 'page-planning.png'}, {out / 'page-done.png'}, "
          f"{out / 'page-tablet.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
