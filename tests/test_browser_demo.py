"""Notebook 07 in a real browser: JupyterLab on localhost, a headless Chromium driven by Playwright.

It opens the notebook, runs every cell, clicks two known pixels of the demo widget's image and
checks that the readout names them (within 1 frame pixel), presses Imagine and waits for the plan,
clicks a third time (a new "this"; the plan is cleared), clicks again on the image shown at another
size, and presses Reset. It fails, never skips, when the browser cannot start: the system's
Chromium (Debian's ``chromium`` package, ``apt-get install -y chromium``) and the ``playwright``
package (environment.txt) are part of the course's test setup.
"""
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from ttlib import config

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
NOTEBOOK = "07_this_and_that_demo.ipynb"
RUN_ALL_S = 300          # the notebook in the ci profile, "run all" to the last cell (generous: a busy machine)
PLAN_S = 120             # Imagine to the plan playing (generous, as above)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_server(url: str, proc, log: Path, timeout: float = 60) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            tail = log.read_text()[-2000:]
            pytest.fail(f"jupyter lab exited with code {proc.returncode}:\n{tail}")
        try:
            with urllib.request.urlopen(url + "api/status", timeout=2):
                return
        except OSError:
            time.sleep(0.5)
    pytest.fail(f"jupyter lab did not answer at {url} within {timeout} s:\n{log.read_text()[-2000:]}")


@pytest.fixture
def lab(tmp_path):
    """JupyterLab serving a copy of notebook 07 (no token), its settings in the temp folder."""
    root = tmp_path / "root"
    root.mkdir()
    shutil.copy(config.REPO_ROOT / "solutions" / NOTEBOOK, root / NOTEBOOK)
    settings = tmp_path / "lab_settings" / "@jupyterlab" / "apputils-extension"
    settings.mkdir(parents=True)
    (settings / "notification.jupyterlab-settings").write_text(
        json.dumps({"fetchNews": "false", "checkForUpdates": False}))
    tracker = tmp_path / "lab_settings" / "@jupyterlab" / "notebook-extension"
    tracker.mkdir(parents=True)     # every cell in the page, so the widget is there to click wherever it is
    (tracker / "tracker.jupyterlab-settings").write_text(json.dumps({"windowingMode": "none"}))
    port = free_port()
    env = {**os.environ, "TT_PROFILE": "ci", "OMP_NUM_THREADS": "1",
           "JUPYTER_CONFIG_DIR": str(tmp_path / "config"), "JUPYTER_RUNTIME_DIR": str(tmp_path / "runtime"),
           "JUPYTERLAB_SETTINGS_DIR": str(tmp_path / "lab_settings"),
           "JUPYTERLAB_WORKSPACES_DIR": str(tmp_path / "workspaces")}
    log = open(tmp_path / "lab.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "jupyter", "lab", "--no-browser", "--ServerApp.ip=127.0.0.1",
         f"--ServerApp.port={port}", "--ServerApp.port_retries=0", "--ServerApp.token=", "--ServerApp.password=",
         f"--ServerApp.root_dir={root}", "--ServerApp.allow_root=True", "--LabApp.expose_app_in_browser=True"],
        env=env, stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}/"
    try:
        wait_for_server(url, proc, tmp_path / "lab.log")
        yield url, root, tmp_path
    finally:
        try:
            urllib.request.urlopen(urllib.request.Request(url + "api/shutdown", method="POST"), timeout=5)
        except OSError:
            pass
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.terminate()
            proc.wait(timeout=10)
        log.close()


def start_browser(playwright):
    """The system's Chromium, headless; a failure says how to install it (never a skip)."""
    if not Path(CHROMIUM).exists():
        pytest.fail(f"no Chromium at {CHROMIUM}: install it with `apt-get install -y chromium` "
                    f"(Playwright's own browser download is not used)")
    try:
        return playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
    except Exception as e:                                   # noqa: BLE001: any launch failure fails
        pytest.fail(f"the headless Chromium at {CHROMIUM} did not start: {e}")


NOTEBOOK_STATE = """() => {
  const nb = window.jupyterapp && window.jupyterapp.shell.currentWidget;
  if (!nb || !nb.content || !nb.sessionContext || !nb.sessionContext.session) return null;
  const kernel = nb.sessionContext.session.kernel;
  const cells = nb.content.widgets.map(c => c.model.toJSON());
  const code = cells.filter(c => c.cell_type === 'code');
  const errors = code.flatMap(c => (c.outputs || []).filter(o => o.output_type === 'error')
                                   .map(o => o.ename + ': ' + o.evalue));
  return {status: kernel ? kernel.status : 'none', done: code.filter(c => c.execution_count !== null).length,
          cells: code.length, errors};
}"""


def run_all_cells(page) -> dict:
    page.wait_for_function("() => window.jupyterapp && window.jupyterapp.shell.currentWidget"
                           " && window.jupyterapp.shell.currentWidget.sessionContext", timeout=60_000)
    page.evaluate("async () => { const nb = window.jupyterapp.shell.currentWidget;"
                  " await nb.context.ready; await nb.sessionContext.ready; }")
    page.wait_for_function(f"() => {{ const s = ({NOTEBOOK_STATE})(); return s && s.status === 'idle'; }}",
                           timeout=60_000)
    page.evaluate("() => window.jupyterapp.commands.execute('notebook:run-all-cells')")
    end = time.monotonic() + RUN_ALL_S
    state = None
    while time.monotonic() < end:
        state = page.evaluate(NOTEBOOK_STATE)
        if state["errors"]:
            pytest.fail(f"notebook 07 raised in the browser: {state['errors']}")
        if state["done"] == state["cells"] and state["status"] == "idle":
            return state
        time.sleep(1)
    pytest.fail(f"notebook 07 did not finish within {RUN_ALL_S} s in the browser: {state}")


def readout(page) -> str:
    return page.locator(".tt-points").first.inner_text()


def status(page) -> str:
    return page.locator(".tt-status").first.inner_text()


def click_pixel(page, x: int, y: int) -> None:
    """Click the middle of frame pixel (x, y) on the widget's image, as it is shown now."""
    img = page.locator("img.tt-frame").first
    img.scroll_into_view_if_needed()
    box = img.bounding_box()
    page.mouse.click(box["x"] + (x + 0.5) * box["width"] / 96, box["y"] + (y + 0.5) * box["height"] / 64)


def wait_for_readout(page, pattern: str, timeout: float = 15) -> re.Match:
    end = time.monotonic() + timeout
    text = ""
    while time.monotonic() < end:
        text = readout(page)
        m = re.search(pattern, text)
        if m:
            return m
        time.sleep(0.2)
    pytest.fail(f"the points' readout never matched {pattern!r}: it says {text!r} (status: {status(page)!r})")


def assert_near(m: re.Match, x: int, y: int) -> None:
    gx, gy = float(m.group(1)), float(m.group(2))
    assert abs(gx - x) <= 1 and abs(gy - y) <= 1, f"clicked pixel ({x}, {y}), the widget read ({gx}, {gy})"


def test_notebook_07_runs_and_takes_clicks_in_a_real_browser(lab):
    from playwright.sync_api import sync_playwright

    url, root, tmp = lab
    with sync_playwright() as pw:
        browser = start_browser(pw)
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        try:
            page.goto(url + f"lab/tree/{NOTEBOOK}", wait_until="domcontentloaded", timeout=60_000)
            state = run_all_cells(page)
            print(f"notebook 07: {state['cells']} code cells ran in the browser")
            page.locator("img.tt-frame").first.scroll_into_view_if_needed(timeout=30_000)
            page.locator("img.tt-frame").first.wait_for(state="visible", timeout=30_000)

            click_pixel(page, 20, 40)                                      # "this"
            m = wait_for_readout(page, r"this \(([\d.]+), ([\d.]+)\) · there: click")
            assert_near(m, 20, 40)
            click_pixel(page, 70, 15)                                      # "there"
            m = wait_for_readout(page, r"there \(([\d.]+), ([\d.]+)\)")
            assert_near(m, 70, 15)
            assert "'there' set" in status(page)

            page.locator(".widget-button", has_text="Imagine").first.click()
            page.locator(".tt-plan img").first.wait_for(state="visible", timeout=PLAN_S * 1000)
            assert "the judge" in status(page), status(page)
            print("after Imagine:", status(page))
            page.locator(".tt-frame").first.evaluate("el => el.closest('.jp-OutputArea').scrollIntoView()")
            page.screenshot(path=str(tmp / "browser_demo_plan.png"))
            print("screenshot:", tmp / "browser_demo_plan.png")

            click_pixel(page, 50, 30)                                      # a third click: over again
            m = wait_for_readout(page, r"this \(([\d.]+), ([\d.]+)\) · there: click")
            assert_near(m, 50, 30)
            page.wait_for_function("() => document.querySelectorAll('.tt-plan img').length === 0",
                                   timeout=10_000)

            page.locator("img.tt-frame").first.evaluate(                   # shown at another size
                "el => { el.style.width = '300px'; el.style.height = '200px'; }")
            click_pixel(page, 80, 50)
            m = wait_for_readout(page, r"there \(([\d.]+), ([\d.]+)\)")
            assert_near(m, 80, 50)
            box = page.locator("img.tt-frame").first.bounding_box()
            assert abs(box["width"] - 300) < 1, box

            page.locator(".widget-button", has_text="Reset points").first.click()
            wait_for_readout(page, r"this: click the block to move")
            print("after Reset:", readout(page))
        except BaseException:
            page.screenshot(path=str(tmp / "browser_demo_failure.png"), full_page=True)
            print("screenshot:", tmp / "browser_demo_failure.png", "| lab log:", tmp / "lab.log")
            raise
        finally:
            browser.close()


def test_a_browser_that_cannot_start_fails_and_never_skips(monkeypatch, tmp_path):
    class NoLaunch:
        class chromium:
            @staticmethod
            def launch(**kw):
                raise RuntimeError("Target page, context or browser has been closed")

    with pytest.raises(pytest.fail.Exception, match="did not start"):
        start_browser(NoLaunch)
    monkeypatch.setattr(sys.modules[__name__], "CHROMIUM", str(tmp_path / "no-chromium"))
    with pytest.raises(pytest.fail.Exception, match="apt-get install -y chromium"):
        start_browser(NoLaunch)
