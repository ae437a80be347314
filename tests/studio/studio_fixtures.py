"""Fixtures of the studio tests: a measured plant (a chirp on the twin, identified by the real
CLI), ``rdht studio`` as a real process on 127.0.0.1, and headless Chromium driven by Selenium.

Not a conftest.py: a second module named ``conftest`` would shadow tests/conftest.py for the
tests that import from it. The test modules import the fixtures from here (their functions
are named apart from the fixture names, so the import is not shadowed by the arguments).

The browser tests skip only off CI when Chromium or its driver is missing; with CI=true a
missing browser fails them (.ci/run installs Debian's chromium and chromium-driver).
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
START_TIMEOUT_S = 60.0  # a cold start imports numpy, scipy and reads the log (a few s here)
STOP_TIMEOUT_S = 15.0
PAGE_TIMEOUT_S = 60.0


def rdht(args, cwd, timeout=120.0) -> subprocess.CompletedProcess:
    """The real command line, as a user runs it (``python -m rdht``)."""
    return subprocess.run(
        [sys.executable, "-m", "rdht", *args], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="session", name="measured_dir")
def measured_dir_fixture(tmp_path_factory):
    """A folder with chirp.csv (the twin's 150 cm bench, 8 s chirp 0-100 Hz) and the plant.json
    that ``rdht identify --save`` writes for it."""
    from rdht.twin import Bench, paper_bench

    d = tmp_path_factory.mktemp("studio")
    Bench(paper_bench(1.5), seed=2).chirp(0.0, 100.0, 8.0, 0.5).to_csv(d / "chirp.csv")
    r = rdht(["identify", "chirp.csv", "--save", "plant.json"], cwd=d)
    assert r.returncode == 0, r.stderr
    return d


class StudioProcess:
    """``rdht studio ARGS --port 0 --no-browser`` in ``cwd``; its address from the line it prints,
    its terminal output collected line by line."""

    def __init__(self, args, cwd, browser: bool = False, env=None) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "rdht", "studio", *args, "--port", "0", *([] if browser else ["--no-browser"])],
            cwd=cwd,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.out: queue.Queue = queue.Queue()
        self.stdout_lines: list[str] = []
        self.stderr_lines: list[str] = []
        for stream, sink in ((self.proc.stdout, self.stdout_lines), (self.proc.stderr, self.stderr_lines)):
            threading.Thread(target=self._pump, args=(stream, sink), daemon=True).start()
        self.url = None
        end = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < end:
            m = re.search(r"http://127\.0\.0\.1:(\d+)/", " ".join(self.stdout_lines))
            if m:
                self.url, self.port = m.group(0), int(m.group(1))
                break
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        if self.url is None:
            self.stop()
            raise AssertionError(f"rdht studio did not start: {self.stdout_lines} {self.stderr_lines}")

    @staticmethod
    def _pump(stream, sink) -> None:
        for line in stream:
            sink.append(line.rstrip("\n"))

    def wait_for_stderr(self, found, timeout_s: float = 30.0) -> bool:
        """Whether a terminal line for which ``found(line)`` holds arrives within ``timeout_s``:
        a thread reads the terminal, so a line printed before a reply may reach the list a
        moment after it."""
        end = time.monotonic() + timeout_s
        while not any(found(line) for line in self.stderr_lines):
            if time.monotonic() > end:
                return False
            time.sleep(0.05)
        return True

    def stop(self) -> int:
        """Ctrl-C (SIGINT), as a user stops it; the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                raise AssertionError("rdht studio did not stop on SIGINT") from None
        time.sleep(0.1)  # let the pumps read the last lines
        return self.proc.returncode


@pytest.fixture(scope="module", name="studio")
def studio_fixture(measured_dir):
    """``rdht studio plant.json`` serving the measured plant."""
    s = StudioProcess(["plant.json"], measured_dir)
    yield s
    s.stop()


def _need_browser() -> None:
    missing = [name for name, path in (("chromium", CHROMIUM), ("chromedriver", CHROMEDRIVER)) if path is None]
    if not missing:
        return
    why = f"{' and '.join(missing)} not installed (Debian packages chromium, chromium-driver)"
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true but {why}: .ci/run must install them; the browser tests do not skip on CI")
    pytest.skip(why)


@pytest.fixture(scope="module", name="browser")
def browser_fixture():
    """Headless Chromium (the system's), 1400x1000."""
    _need_browser()
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,1000"):
        opts.add_argument(a)
    driver = webdriver.Chrome(options=opts, service=Service(CHROMEDRIVER))
    driver.set_page_load_timeout(PAGE_TIMEOUT_S)
    driver.set_script_timeout(PAGE_TIMEOUT_S)
    yield driver
    driver.quit()


def wait_for(driver, script: str, timeout: float = PAGE_TIMEOUT_S):
    """Poll ``return <script>`` in the page until it is truthy; its value."""
    end = time.monotonic() + timeout
    while True:
        v = driver.execute_script(f"return {script}")
        if v:
            return v
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {script}")
        time.sleep(0.05)


def settled(driver) -> None:
    """Wait until the page has no design request in flight or pending."""
    wait_for(driver, "window.studio && window.studio.idle() && !window.studio.pendingCert")


def open_page(driver, url: str) -> None:
    driver.get(url)
    wait_for(driver, "window.studio && window.studio.state !== null")
    if driver.execute_script("return window.studio.state.plant !== null"):
        wait_for(driver, "window.studio.design !== null")
    settled(driver)
