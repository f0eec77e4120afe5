"""Headless Chromium on the viewer's page while ``pico run`` drives a lockstep hospital mission.

Needs Debian's ``chromium`` and ``chromium-driver``: the test fails without them in CI (where
``CI`` is set) and skips with a message elsewhere. With ``PICO_DOCS_SCREENSHOT=1`` it also
writes the screenshot to ``docs/viewer-page.png`` (the one in the README).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import typing
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest

from common.render import MapFrame
from pico.stack import free_port
from services.supervisor.hospital import State
from services.viewer.service import ViewerConfig
from tests.conftest import wait_until
from worlds import load_world

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
DOCS_SCREENSHOT = Path(__file__).resolve().parents[2] / "docs" / "viewer-page.png"


def need_browser() -> None:
    if CHROMIUM and CHROMEDRIVER:
        return
    message = "the browser test needs Debian's chromium and chromium-driver (apt-get install)"
    if os.environ.get("CI"):
        pytest.fail(f"{message}: missing in CI")
    pytest.skip(message)


def answers(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=1):
            return True
    except OSError:
        return False


def headless_chromium():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service as DriverService

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1500,1100"):
        options.add_argument(flag)
    return webdriver.Chrome(service=DriverService(CHROMEDRIVER), options=options)


def test_chromium_shows_the_map_and_the_supervisor_state_of_a_running_mission(tmp_path):
    need_browser()
    port = free_port()
    run = subprocess.Popen(
        [sys.executable, "-m", "pico.cli", "run", "hospital", "--cabinets", "0", "3", "1", "5",
         "--http", f"127.0.0.1:{port}", "--report", str(tmp_path / "report.json")],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}/"
    browser = None
    try:
        wait_until(lambda: answers(url), timeout=60, what="the viewer's page")
        browser = headless_chromium()
        browser.get(url)
        states = typing.get_args(State)

        def panel_rows() -> list[str]:  # read in one go: the panel is rewritten every second
            return browser.execute_script(
                "return Array.from(document.querySelectorAll('#state tr'), r => r.innerText)"
            )

        def supervisor_row() -> str:
            return next((r for r in panel_rows() if r.startswith("supervisor")), "")

        def driving() -> bool:
            row = supervisor_row()
            return any(f"state: {s}" in row for s in states if s not in ("IDLE", "FINISHED"))

        view = browser.find_element("id", "views")
        stack = {"sim", "localizer", "mapper", "planner", "controller", "supervisor", "viewer"}

        def shown() -> set[str]:
            return {r.split()[0] for r in panel_rows()[1:] if r.strip()}  # below the header

        wait_until(
            lambda: (
                driving()
                and stack <= shown()
                and browser.execute_script("return arguments[0].naturalWidth", view)
            ),
            timeout=30,
            what="the supervisor's state and the first frame on the page",
        )
        time.sleep(0.5)  # a few more frames of the stream
        png = browser.get_screenshot_as_png()
        rows = panel_rows()
        row = supervisor_row()
        natural = browser.execute_script("return arguments[0].naturalWidth", view)
        box, ratio = view.rect, browser.execute_script("return window.devicePixelRatio")
        panel = browser.find_element("id", "state").rect
    finally:
        if browser is not None:
            browser.quit()
        run.send_signal(signal.SIGINT)  # the run stops every service it started
        output = run.communicate(timeout=30)[0]
    (tmp_path / "viewer-page.png").write_bytes(png)
    if os.environ.get("PICO_DOCS_SCREENSHOT"):
        DOCS_SCREENSHOT.write_bytes(png)
    shot = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)

    def crop(rect: dict[str, float]) -> np.ndarray:
        x0, y0 = int(rect["x"] * ratio), int(rect["y"] * ratio)
        return shot[y0 : y0 + int(rect["height"] * ratio), x0 : x0 + int(rect["width"] * ratio)]

    assert row.split()[:2] == ["supervisor", "yes"], output  # its liveliness token is up
    assert any(f"state: {s}" in row for s in states), row
    assert stack <= {r.split()[0] for r in rows[1:]}, rows  # every service's row
    # the map view: a known wall is drawn dark where the viewer's own geometry puts it
    frame = MapFrame.around(load_world("hospital"), ViewerConfig().width_px)
    scale = box["width"] * ratio / natural
    image = crop(box)
    col, row_px = (frame.px(np.array([0.0, 2.0])) * scale).astype(int)  # on the west wall
    patch = image[max(row_px - 2, 0) : row_px + 3, max(col - 2, 0) : col + 3]
    assert patch.min() < 80, "no wall where the west wall of the hospital is"
    assert image.std() > 20 and len(np.unique(image.reshape(-1, 3), axis=0)) > 50
    # the state panel is drawn, not blank
    assert crop(panel).std() > 10
