"""The live view in a real browser: Debian's Chromium, headless, driven by Selenium through the
system chromedriver. A lockstep run with ``--view``: the page loads, the node states appear, the
plots move over 2 s, an SDO transfer shows decoded in the trace; a run's candump log replayed by
``hil view --log`` shows the same; a fault injected into ``hil rig --control --view`` by
``hil inject`` is listed with its time, parameters and window.

Where Chromium is missing the tests skip, except under CI (CI=true), where they fail: CI's
``.ci/run`` installs it, so a skip there would hide a broken step. Wall-clock waits are generous
and only bound how long an outcome may take to appear.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
#: How long an outcome may take to show [s of wall time] (a loaded CI machine).
PATIENCE_S = 120.0


def _need_chromium() -> None:
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if shutil.which(p) is None]
    if not missing:
        return
    why = (f"{', '.join(missing)} not found (Debian: apt-get install chromium chromium-driver; "
           ".ci/run installs them)")
    if os.environ.get("CI") == "true":
        pytest.fail(f"under CI the browser test must run: {why}")
    pytest.skip(why)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    _need_chromium()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1400,1100"):
        opts.add_argument(arg)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.set_page_load_timeout(PATIENCE_S)
    try:
        yield driver
    finally:
        driver.quit()


class _Served:
    """A ``python -m hil`` process that serves the view; its stderr read line by line."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "hil", *args], cwd=ROOT,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_line(self, pattern: str) -> re.Match[str]:
        deadline = time.monotonic() + PATIENCE_S
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if (hit := re.search(pattern, line)) is not None:
                    return hit
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.1)
        raise AssertionError(f"no line matching {pattern!r} from the view's process; it wrote:\n"
                             + "\n".join(self.lines))

    @property
    def url(self) -> str:
        return self.wait_line(r"view: (http://127\.0\.0\.1:\d+/)").group(1)

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def _until(what: str, check: Callable[[], Any]) -> Any:
    deadline = time.monotonic() + PATIENCE_S
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"the page never showed {what}")


def _js(driver: Any, script: str) -> Any:
    return driver.execute_script(script)


_NODE_STATES = """return Array.from(document.querySelectorAll('#nodes tbody tr')).map(
  r => [r.dataset.node, r.cells[1].textContent, r.cells[2].textContent]);"""
_PLOT = "return document.getElementById('plot-angles').toDataURL();"
_SDO = "return document.getElementById('sdo').textContent;"
_TRACE = "return document.getElementById('trace').textContent;"


def _check_page(driver: Any, url: str) -> None:
    """What both the live run and the replay must show."""
    driver.get(url)
    assert driver.title == "IC DDR HIL view"
    states = _until("both axes OPERATIONAL and OPERATION_ENABLED", lambda: (
        s if len(s := _js(driver, _NODE_STATES)) == 2
        and all(r[1] == "OPERATIONAL" and r[2] == "OPERATION_ENABLED" for r in s) else None))
    assert [r[0] for r in states] == ["1", "2"]
    before = _js(driver, _PLOT)
    t_before = float(_js(driver, "return document.getElementById('time').textContent"))
    time.sleep(2.0)
    assert _js(driver, _PLOT) != before, "the joint-angle plot did not change over 2 s"
    t_after = float(_js(driver, "return document.getElementById('time').textContent"))
    assert t_after > t_before
    pattern = re.compile(r"axis [12] SDO write 0x6060:00 Modes of operation = -?\d+ \(1 byte, ")
    _until("an SDO transfer decoded in the SDO list", lambda: pattern.search(_js(driver, _SDO)))
    _until("an SDO transfer decoded in the trace", lambda: pattern.search(_js(driver, _TRACE)))


def test_live_run_in_the_browser(browser: Any) -> None:
    """`hil run --view` (lockstep; the movements twice, so that the run outlasts the checks on a
    fast machine): node states, moving plots, a decoded SDO transfer, in Chromium."""
    served = _Served("run", "--job", "movements", "--robot", "design", "--repeat", "2", "--quiet",
                     "--view", "--view-port", "0")
    try:
        _check_page(browser, served.url)
        assert served.proc.poll() is None, "the run ended before the checks: they saw a live run"
    finally:
        served.stop()


def test_replayed_log_in_the_browser(browser: Any, tmp_path: Path) -> None:
    """`hil view --log` of a run's candump log (movement I) shows the same in Chromium."""
    log = tmp_path / "run.log"
    subprocess.run([sys.executable, "-m", "hil", "run", "--job", "movements", "--robot", "design",
                    "--movements", "I", "--quiet", "--log", str(log)], cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL, timeout=20 * PATIENCE_S)
    replay = _Served("view", "--log", str(log), "--port", "0")
    try:
        _check_page(browser, replay.url)
        src = _js(browser, "return document.getElementById('source').textContent")
        assert src == f"replay of {log}"
    finally:
        replay.stop()


_INJECTIONS = "return document.getElementById('injections').textContent;"


def test_injection_shown_in_the_browser(browser: Any) -> None:
    """`hil rig --control 0 --view` (real time, slowed, lag tolerated; no master on its bus) and
    `hil inject resolver_offset`: the page's "Injected faults" panel
    lists it at the virtual time the rig printed for it and `hil inject` answered, with its
    parameters and its window (applied time + 2 s, as asked with --until 2)."""
    from hil.buses import fresh_virtual_channel

    served = _Served("rig", "--interface", "virtual", "--channel", fresh_virtual_channel(),
                     "--control", "0", "--view", "--view-port", "0", "--time-scale", "0.5",
                     "--max-lag", "1000", "--duration", "3600")
    try:
        url = served.url
        port = served.wait_line(r"control interface on 127\.0\.0\.1:(\d+)").group(1)
        browser.get(url)
        assert browser.title == "IC DDR HIL view"
        _until("the page's first snapshot", lambda: _js(browser, "return document.body.dataset.updates"))
        assert _js(browser, _INJECTIONS) == ""
        answer = subprocess.run(
            [sys.executable, "-m", "hil", "inject", "resolver_offset", "--node", "1",
             "--offset-counts", "300", "--until", "2", "--port", port], cwd=ROOT,
            capture_output=True, text=True, timeout=PATIENCE_S, check=True).stdout
        hit = re.search(r"injected resolver_offset at t=(\d+\.\d{6}) s \(tick \d+\); "
                        r"window (\d+\.\d{6}) \.\. (\d+\.\d{6}) s", answer)
        assert hit is not None, answer
        t, lo, hi = hit.groups()
        assert lo == t and float(hi) == pytest.approx(float(t) + 2, abs=2e-6)
        served.wait_line(rf"rig: t={t} s inject resolver_offset nodes=\[1\] until_s=2 "
                         "offset_counts=300")
        want = (f"#1 {t} s inject resolver_offset nodes=[1] until_s=2 offset_counts=300 "
                f"window {t} .. {hi} s")
        _until(f"{want!r} in the Injected faults panel", lambda: want in _js(browser, _INJECTIONS))
    finally:
        served.stop()
