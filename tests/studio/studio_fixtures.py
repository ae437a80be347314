"""Fixtures of the studio tests: a measured plant (a chirp on the twin, identified by the CLI),
the server ``rdht studio`` runs, served in this process on 127.0.0.1 (and, for the tests of the
process itself, ``rdht studio`` as a real process), and headless Chromium driven by Selenium.

Not a conftest.py: a second module named ``conftest`` would shadow tests/conftest.py for the
tests that import from it. The test modules import the fixtures from here (their functions
are named apart from the fixture names, so the import is not shadowed by the arguments).
pytest gives each module that imports a fixture its own copy of it, so a session scope alone
would build the measured plant, the server and the browser once per module: :func:`shared`
builds each once per test process and closes it when the session ends.

The browser tests skip only off CI when Chromium or its driver is missing; with CI=true a
missing browser fails them (.ci/run installs Debian's chromium and chromium-driver).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import json
import os
import pathlib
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

_SHARED: dict = {}
_CLOSE = contextlib.ExitStack()


def shared(request, key: str, make):
    """The value of the context manager ``make()`` entered once per test process under ``key``;
    every one entered is exited when the session ends (in the reverse order)."""
    if key not in _SHARED:
        if not _SHARED:
            request.config.add_cleanup(_CLOSE.close)
        _SHARED[key] = _CLOSE.enter_context(make())
    return _SHARED[key]


@contextlib.contextmanager
def working_folder(path):
    """``path`` as the working folder for the block, as a user's shell would have it: a plant
    file's source log (a relative path) is looked for there, and studio writes files there."""
    here = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(here)


class Ran:
    """What an ``rdht`` command returned and printed, as :class:`subprocess.CompletedProcess`
    has it: ``returncode``, ``stdout``, ``stderr``."""

    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def rdht(args, cwd) -> Ran:
    """``rdht ARGS`` run in ``cwd`` in this process (:func:`rdht.cli.main`, what the console
    script calls): the exit code and what it printed. The console script as a process is what
    the tests of ``rdht studio`` as a process and each command's own tests run."""
    from rdht.cli import main

    out, err = io.StringIO(), io.StringIO()
    with working_folder(cwd), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return Ran(code, out.getvalue(), err.getvalue())


@functools.cache
def tune_saved(cwd, *argv) -> tuple[Ran, pathlib.Path]:
    """``rdht tune --plant plant.json ARGV --json --save FILE`` run in ``cwd`` once per
    arguments in a test process: what it returned and printed, and FILE (a name of its own
    per arguments; written unless the save was refused). Tests of the page and of its
    computations compare with the same run; none changes what it returns or writes."""
    tag = hashlib.sha256(json.dumps(argv).encode()).hexdigest()[:16]
    path = pathlib.Path(cwd) / f"tuned_{tag}.json"
    return rdht(["tune", "--plant", "plant.json", *argv, "--json", "--save", path.name], cwd=cwd), path


def tune_json(cwd, *argv) -> dict:
    """What ``rdht tune --plant plant.json ARGV --json --save FILE`` prints in ``cwd``
    (:func:`tune_saved`: --save adds only the file's name to what --json prints)."""
    r, _ = tune_saved(cwd, *argv)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _measure(tmp_path_factory):
    from rdht.twin import Bench, paper_bench

    d = tmp_path_factory.mktemp("studio")
    Bench(paper_bench(1.5), seed=2).chirp(0.0, 100.0, 8.0, 0.5).to_csv(d / "chirp.csv")
    r = rdht(["identify", "chirp.csv", "--save", "plant.json"], cwd=d)
    assert r.returncode == 0, r.stderr
    return contextlib.nullcontext(d)


def measured_folder(request, tmp_path_factory):
    """A folder with chirp.csv (the twin's 150 cm bench, 8 s chirp 0-100 Hz) and the plant.json
    that ``rdht identify --save`` writes for it. Shared by every studio test: each writes only
    files of its own names there."""
    return shared(request, "measured_dir", lambda: _measure(tmp_path_factory))


@pytest.fixture(scope="session", name="measured_dir")
def measured_dir_fixture(request, tmp_path_factory):
    """:func:`measured_folder`."""
    return measured_folder(request, tmp_path_factory)


class StudioThread:
    """The server of ``rdht studio SOURCE --port 0`` started in ``cwd``
    (:func:`rdht.cli.studio.open_studio`), served on a thread of this process: ``port``,
    ``url``, ``folder`` (``cwd``). What it prints (a file it cannot read, each save) goes to this process's stderr.
    A context manager: it stops serving and closes its socket on exit."""

    def __init__(self, source, cwd) -> None:
        from rdht.cli.studio import open_studio

        with working_folder(cwd):
            self.server = open_studio(source, 0)
        self.folder = pathlib.Path(cwd)
        self.port, self.url = self.server.port, self.server.url
        self._thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
        self._thread.start()

    def __enter__(self) -> StudioThread:
        return self

    def __exit__(self, *exc) -> None:
        self.server.shutdown()
        self._thread.join(STOP_TIMEOUT_S)
        self.server.server_close()


@pytest.fixture(scope="session", name="studio")
def studio_fixture(request, tmp_path_factory):
    """``rdht studio plant.json``'s server in :func:`measured_folder`, served in this process."""
    return shared(request, "studio", lambda: StudioThread("plant.json", measured_folder(request, tmp_path_factory)))


class StudioProcess:
    """``rdht studio ARGS --port 0 --no-browser`` in ``cwd`` as a real process; its address from
    the line it prints, its terminal output collected line by line."""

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
        self.stdout_lines: list[str] = []
        self.stderr_lines: list[str] = []
        self._pumps = [
            threading.Thread(target=self._pump, args=(stream, sink), daemon=True)
            for stream, sink in ((self.proc.stdout, self.stdout_lines), (self.proc.stderr, self.stderr_lines))
        ]
        for pump in self._pumps:
            pump.start()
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
        for pump in self._pumps:  # each ends at its pipe's end: every last line is read
            pump.join(STOP_TIMEOUT_S)
        return self.proc.returncode


def _need_browser() -> None:
    missing = [name for name, path in (("chromium", CHROMIUM), ("chromedriver", CHROMEDRIVER)) if path is None]
    if not missing:
        return
    why = f"{' and '.join(missing)} not installed (Debian packages chromium, chromium-driver)"
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true but {why}: .ci/run must install them; the browser tests do not skip on CI")
    pytest.skip(why)


@contextlib.contextmanager
def _chromium():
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
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture(scope="session", name="browser")
def browser_fixture(request):
    """Headless Chromium (the system's), 1400x1000; one for every browser test, each of which
    loads the page it needs (:func:`open_page`), so none sees another's page state."""
    _need_browser()
    return shared(request, "browser", _chromium)


#: how often :func:`wait_for` evaluates its expression in the page, ms
POLL_MS = 10
#: the body of :func:`wait_for`'s asynchronous script: ``check`` polled in the page until it is
#: truthy or ``arguments[0]`` ms have passed; what it throws ends the wait with its message
_WAIT_JS = """
const [timeoutMs, pollMs, done] = arguments;
const end = Date.now() + timeoutMs;
(function poll() {
  let v;
  try { v = check(); } catch (e) { done({error: String(e)}); return; }
  if (v) { done({value: v}); return; }
  if (Date.now() > end) { done({timeout: true}); return; }
  setTimeout(poll, pollMs);
})();
"""


def wait_for(driver, script: str, timeout: float = PAGE_TIMEOUT_S):
    """Wait until ``script`` (an expression) is truthy in the page; its value.

    The page polls it itself (every POLL_MS, one script call from here), so a wait ends as soon
    as the page gets there, without a round trip to the driver per poll."""
    end = time.monotonic() + timeout
    while True:
        # each call below the driver's own script timeout; a longer wait takes several
        ms = round(max(0.0, min(end - time.monotonic(), PAGE_TIMEOUT_S - 1.0)) * 1e3)
        r = driver.execute_async_script(f"const check = () => ({script});\n{_WAIT_JS}", ms, POLL_MS)
        if r.get("error") is not None:
            raise AssertionError(f"{script} threw {r['error']}")
        if not r.get("timeout"):
            return r["value"]
        if time.monotonic() >= end:
            raise AssertionError(f"timed out waiting for {script}")


def type_over(element, *keys) -> None:
    """Type ``keys`` over an input's text, as a user does: the text selected (Ctrl+A) and typed
    over. WebDriver's clear() empties the field and blurs it: a "change" no user fires (on a
    number field of the page, a design request for the empty field, refused and shown)."""
    from selenium.webdriver.common.keys import Keys

    element.send_keys(Keys.CONTROL, "a", Keys.NULL, *keys)  # NULL: Ctrl released


def settled(driver) -> None:
    """Wait until the page has no design request in flight or pending."""
    wait_for(driver, "window.studio && window.studio.idle() && !window.studio.pendingCert")


def open_page(driver, url: str) -> None:
    driver.get(url)
    wait_for(driver, "window.studio && window.studio.state !== null")
    if driver.execute_script("return window.studio.state.plant !== null"):
        wait_for(driver, "window.studio.design !== null")
    settled(driver)
