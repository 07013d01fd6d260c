"""End to end: notebook 02 in a real JupyterLab, driven by headless Chromium (Playwright).

Runs all cells, moves the theta_f slider of the design explorer and checks that the
figure changes. Needs Debian's chromium, the playwright package and JupyterLab; CI
installs them and sets TWOMASS_E2E=1, which turns a missing piece into a failure.
"""

import importlib.util
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
MISSING = [
    name
    for name, ok in (
        ("chromium", os.path.exists(CHROMIUM)),
        ("playwright", importlib.util.find_spec("playwright") is not None),
        ("jupyterlab", importlib.util.find_spec("jupyterlab") is not None),
    )
    if not ok
]
REQUIRED = os.environ.get("TWOMASS_E2E") == "1"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def lab(tmp_path):
    if MISSING:
        if REQUIRED:
            pytest.fail(f"end-to-end test required but missing: {', '.join(MISSING)}")
        pytest.skip(f"missing {', '.join(MISSING)} (CI installs them)")
    import jupytext

    nb = jupytext.read(ROOT / "notebooks" / "02_lp_design.py")  # the paired .ipynb, as jupytext makes it
    for cell in nb.cells:
        if "parameters" in cell.metadata.get("tags", []):
            cell.source = cell.source.replace('DATA = "../data"', f"DATA = {str(tmp_path / 'data')!r}")
    jupytext.write(nb, tmp_path / "02_lp_design.ipynb")
    port = _free_port()
    env = dict(os.environ, JUPYTER_CONFIG_DIR=str(tmp_path / "cfg"), JUPYTER_RUNTIME_DIR=str(tmp_path / "rt"))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "jupyter",
            "lab",
            "--no-browser",
            f"--port={port}",
            "--ip=127.0.0.1",
            "--ServerApp.token=twomass",
            f"--ServerApp.root_dir={tmp_path}",
            "--allow-root",
            f"--LabApp.workspaces_dir={tmp_path / 'ws'}",
            "--LabApp.news_url=",
            "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=env,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            urllib.request.urlopen(f"{url}/api/status?token=twomass", timeout=2)
            break
        except OSError:
            if time.monotonic() > deadline or proc.poll() is not None:
                proc.kill()
                raise RuntimeError("JupyterLab did not start") from None
            time.sleep(0.3)
    yield url
    proc.terminate()
    proc.wait(timeout=20)


def test_slider_redraws_the_design(lab, tmp_path):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            headless=True,
            args=[
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
            ],
        )
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        try:
            page.goto(f"{lab}/lab/tree/02_lp_design.ipynb?token=twomass")
            page.wait_for_selector(".jp-Notebook .jp-Cell", timeout=90_000)
            select = page.get_by_role("button", name="Select", exact=True)  # the kernel dialog, if any
            idle = page.locator(".jp-Notebook-ExecutionIndicator[data-status='idle']")
            deadline = time.monotonic() + 90
            while not idle.count() and time.monotonic() < deadline:  # whichever comes first
                if select.count() and select.first.is_visible():
                    select.first.click()
                time.sleep(0.2)
            page.wait_for_selector(".jp-Notebook-ExecutionIndicator[data-status='idle']", timeout=90_000)
            page.get_by_role("menuitem", name="Run", exact=True).click()
            page.get_by_text("Run All Cells", exact=True).click()
            slider = page.locator(".widget-slider", has_text="theta_f")
            slider.wait_for(timeout=120_000)
            img = page.locator(".widget-output img").first
            img.wait_for(timeout=60_000)
            before = img.get_attribute("src")
            status = page.locator(".widget-html", has_text="tf =").first
            assert "tf = 0.725 s" in status.inner_text()
            readout = slider.locator(".widget-readout")
            readout.click()
            page.keyboard.press("Control+A")
            page.keyboard.type("2")
            page.keyboard.press("Enter")
            deadline = time.monotonic() + 60
            while img.get_attribute("src") == before and time.monotonic() < deadline:
                time.sleep(0.2)
            page.screenshot(path=str(tmp_path / "lab.png"))
            assert img.get_attribute("src") != before, "the figure did not change"
            assert "tf = 0.725 s" not in page.locator(".widget-html", has_text="tf =").first.inner_text()
        finally:
            page.screenshot(path=str(tmp_path / "final.png"))
            browser.close()
