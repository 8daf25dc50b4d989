"""The screenshots and recordings of docs/view.md, from the shipped models, in headless Chromium.

    python docs/view/make_screenshots.py        (needs the test extra and Debian's chromium)

Writes docs/view/{spatial,gantry,panda-replay,spatial-recording}.png and the recordings
docs/view/{spatial,panda-replay}.html. The replayed log is the test fixture derived from the public
panda-strip measurements (Mamedov et al., ICRA 2023, `beam_handling`; tests/data/README.md).
"""

import shutil
from pathlib import Path

from playwright.sync_api import sync_playwright

from rfemb.cli._view import replayed
from rfemb.io import load_scenario
from rfemb.view import export_recording, serve

HERE = Path(__file__).resolve().parent
LOG = HERE.parents[1] / "tests" / "data" / "panda_strip_ocp_Z_15cm_1_every2ms.csv.xz"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking"]
FLAGS += ["--disable-component-update", "--disable-sync"]


def _shoot(browser, url: str, path: Path, settle_ms: int = 25_000) -> None:
    """Open `url`, let the scene fade in, hide the client's notices, save a 1280 × 800 screenshot."""
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.goto(url)
    page.wait_for_selector("canvas", timeout=60_000)
    page.wait_for_timeout(settle_ms)
    page.add_style_tag(content=".mantine-Notification-root { display: none !important; }")  # the software-WebGL notice
    page.wait_for_timeout(2_000)
    page.screenshot(path=str(path), timeout=120_000)
    page.close()


def main() -> None:
    scenes = {
        "spatial": (load_scenario("spatial"), 3.6, 10.0),
        "gantry": (load_scenario("gantry"), 1.05, 30.0),
        "panda-replay": (replayed(load_scenario("panda-strip"), LOG), 1.0, 1.0),
    }
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=shutil.which("chromium"), headless=True, args=FLAGS)
        for name, (scenario, t, magnification) in scenes.items():
            viewer = serve(scenario, magnification=magnification)
            viewer.seek(t)
            _shoot(browser, viewer.url, HERE / f"{name}.png")
            if name != "gantry":
                recording = export_recording(scenario, viewer.motion, HERE / "_recording", magnification=magnification)
                recording.replace(HERE / f"{name}.html")
            viewer.stop()
        (HERE / "_recording").rmdir()
        _shoot(browser, (HERE / "spatial.html").as_uri(), HERE / "spatial-recording.png", settle_ms=12_000)
        browser.close()


if __name__ == "__main__":
    main()
