"""The interactive-tuning notebook in a real browser: served by Voila on 127.0.0.1 and driven by
headless Chromium through selenium. Moving the f slider must redraw the figure, with no error on
the page; the screenshots before and after are left in the test's temporary folder. Slow tier;
skipped (with the reason) where Chromium, its driver, selenium or Voila are missing, except
under CI, where ``.ci/run`` installs them and their absence fails."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT

pytestmark = pytest.mark.slow

NOTEBOOK = ROOT / "notebooks" / "interactive-tuning.ipynb"
# Voila executes every cell before it serves the page; the notebook tunes and redraws a few
# times (about 40 s on one core), so the page may take minutes on a loaded machine.
PAGE_TIMEOUT_S = 300.0
REDRAW_TIMEOUT_S = 120.0
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--window-size=1400,1600")


def _missing(why: str) -> None:
    # CI installs everything (.ci/run): there a missing piece is a failure, not a skip.
    if os.environ.get("CI"):
        pytest.fail(why)
    pytest.skip(why)


def _tools() -> tuple[str, str]:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if chromium is None or driver is None:
        _missing("Chromium and chromedriver are not installed "
                 "(Debian: apt-get install chromium chromium-driver)")
    for module in ("selenium", "voila"):
        try:
            __import__(module)
        except ImportError:
            _missing(f"{module} is not installed (the 'test' extra)")
    return chromium, driver


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_listening(port: int, proc: subprocess.Popen, log: Path, timeout_s: float) -> None:
    # A socket, not a page: a GET of the page would start a kernel running the notebook.
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if proc.poll() is not None:
            pytest.fail(f"voila exited with {proc.returncode}:\n{log.read_text()[-3000:]}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=2):
                return
        except OSError:
            time.sleep(0.5)
    pytest.fail(f"voila did not listen on 127.0.0.1:{port} within {timeout_s:.0f} s")


@pytest.fixture()
def served(tmp_path):
    """Voila serving a copy of the notebook beside a link to problems/ (gains.json lands in
    tmp); yields the page's URL."""
    _tools()
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "problems").symlink_to(ROOT / "problems")
    work = tmp_path / "notebooks" / NOTEBOOK.name
    shutil.copy(NOTEBOOK, work)
    port = _free_port()
    log = tmp_path / "voila.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "voila", work.name, "--no-browser", f"--port={port}",
             "--Voila.ip=127.0.0.1", "--show_tracebacks=True"],
            cwd=work.parent, stdout=out, stderr=subprocess.STDOUT,
            env={**os.environ, "MPLBACKEND": "Agg"})
    try:
        _wait_listening(port, proc, log, 60.0)
        yield f"http://127.0.0.1:{port}/"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture()
def browser(tmp_path):
    chromium, driver_path = _tools()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for a in CHROMIUM_FLAGS:
        opts.add_argument(a)
    opts.add_argument(f"--user-data-dir={tmp_path / 'chromium-profile'}")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(options=opts, service=Service(driver_path))
    drv.set_page_load_timeout(PAGE_TIMEOUT_S)
    try:
        yield drv
    finally:
        drv.quit()


def _wait(what: str, timeout_s: float, probe):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        got = probe()
        if got:
            return got
        time.sleep(0.25)
    pytest.fail(f"timed out after {timeout_s:.0f} s waiting for {what}")


def _page_errors(drv) -> list[str]:
    """Error outputs, tracebacks and Voila's error notices on the page."""
    from selenium.webdriver.common.by import By

    found = [e.text[:300] for e in drv.find_elements(
        By.CSS_SELECTOR, '[data-mime-type="application/vnd.jupyter.stderr"], '
                         '[data-mime-type="application/vnd.jupyter.error"], .jp-mod-error')]
    text = drv.find_element(By.TAG_NAME, "body").text
    found += [w for w in ("Traceback", "There was an error when executing cell") if w in text]
    return found


def _console_errors(drv) -> list[str]:
    # The page asks a CDN for fonts; the network is closed there, which is not the notebook's
    # error: only errors of the page itself (its scripts, its own server) count.
    return [e["message"] for e in drv.get_log("browser") if e["level"] == "SEVERE"
            and not (e.get("source") == "network" and "127.0.0.1" not in e["message"])]


def test_f_slider_redraws_the_figure_in_a_browser(served, browser, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    drv = browser
    drv.get(served)
    slider = _wait("the f slider", PAGE_TIMEOUT_S, lambda: drv.find_elements(
        By.XPATH, "//div[contains(@class, 'widget-slider')]"
                  "[label[normalize-space() = 'f (N m s/rad)']]"))[0]
    image = _wait("the figure", PAGE_TIMEOUT_S, lambda: [
        e for e in drv.find_elements(By.CSS_SELECTOR, "img.widget-image")
        if drv.execute_script("return arguments[0].complete && arguments[0].naturalWidth", e)])[0]
    assert not _page_errors(drv), _page_errors(drv)
    readout = slider.find_element(By.CSS_SELECTOR, ".widget-readout")
    handle = slider.find_element(By.CSS_SELECTOR, ".noUi-handle")
    f0 = float(readout.text)
    png0, src0 = image.screenshot_as_png, image.get_attribute("src")
    drv.save_screenshot(str(tmp_path / "before.png"))

    # as a user would: focus the handle, step it with the keyboard
    drv.execute_script("arguments[0].scrollIntoView({block: 'center'});", handle)
    handle.click()
    for _ in range(5):
        handle.send_keys(Keys.ARROW_RIGHT)
    _wait("the readout to move", 10.0, lambda: float(readout.text) != f0)
    f1 = float(readout.text)
    assert f1 > f0
    # the kernel redraws once per step; wait for the figure the last value gives
    _wait("a new figure", REDRAW_TIMEOUT_S, lambda: image.get_attribute("src") != src0
          and image.screenshot_as_png != png0)
    time.sleep(1.0)
    png1 = _wait("the redraws to settle", REDRAW_TIMEOUT_S, _settled(image))
    drv.save_screenshot(str(tmp_path / "after.png"))
    assert png1 != png0
    assert float(readout.text) == f1
    assert not _page_errors(drv), _page_errors(drv)
    assert not _console_errors(drv), _console_errors(drv)
    assert (tmp_path / "after.png").stat().st_size > 10_000


def _settled(image):
    """A probe: the figure's bytes once two looks 2 s apart agree (the queued redraws done)."""
    last: list[bytes] = []

    def probe():
        png = image.screenshot_as_png
        if last and last[-1] == png:
            return png
        last.append(png)
        time.sleep(2.0)
        return None
    return probe
