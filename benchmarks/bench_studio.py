"""``rdht studio``: how long a slider move takes to redraw everything, measured in the browser.

    python benchmarks/bench_studio.py [--moves 25]

A real ``rdht studio plant.json`` process (the twin's 150 cm chirp, identified) and headless
Chromium: the target slider (and the damping slider) is moved to a new value, and the page
records with ``performance.now()`` the time from the slider's input event to the frame after
every plot, number and warning was redrawn (``window.studio.timings``), split into the request
(server compute and transfer) and the drawing. Target: <= 150 ms per move, under load too.
The delay range (the slowest number: a search of the stability edge) follows in a second
request, and a damping move also rescans the certified targets (their shading follows in a
third): both reported apart, the plots do not wait for them.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import numpy as np
from _load import Row, check, cpu_load, print_rows

TARGET_MS = 150.0


def _start(folder: str):
    proc = subprocess.Popen(
        [sys.executable, "-m", "rdht", "studio", "plant.json", "--port", "0", "--no-browser"],
        cwd=folder,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    line = proc.stdout.readline()
    m = re.search(r"http://127\.0\.0\.1:\d+/", line)
    if not m:
        proc.kill()
        raise RuntimeError(f"rdht studio did not start: {line!r}")
    return proc, m.group(0)


def _browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = shutil.which("chromium")
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,1000"):
        opts.add_argument(a)
    return webdriver.Chrome(options=opts, service=Service(shutil.which("chromedriver")))


def _wait(d, script: str, timeout: float = 60.0):
    end = time.monotonic() + timeout
    while not d.execute_script(f"return {script}"):
        if time.monotonic() > end:
            raise RuntimeError(f"timed out waiting for {script}")
        time.sleep(0.005)


_MOVE = """
const s = document.getElementById(arguments[0] + '-slider');
s.value = arguments[1];
s.dispatchEvent(new Event('input', {bubbles: true}));
"""


def _moves(d, field: str, values, with_cert: bool = False):
    """(redraw ms, request ms, draw ms, certified-shading ms, delay-range ms) per move, from the
    page's clock."""
    out = []
    for v in values:
        n = d.execute_script("return window.studio.timings.length")
        n_delay = d.execute_script("return window.studio.delayTimings.length")
        t0 = d.execute_script("const t = performance.now();" + _MOVE + "return t;", field, float(v))
        _wait(d, f"window.studio.timings.length > {n}")
        if with_cert:
            _wait(d, "!window.studio.pendingCert && window.studio.idle()")
            cert_ms = d.execute_script("return performance.now()") - t0
        else:
            _wait(d, "window.studio.idle() && !window.studio.pendingCert")
            cert_ms = float("nan")
        total = d.execute_script("return window.studio.timings[arguments[0]]", n)
        b = d.execute_script("return window.studio.breakdown[window.studio.breakdown.length - 1]")
        delays = d.execute_script("return window.studio.delayTimings")
        delay_ms = delays[n_delay] if len(delays) > n_delay else float("nan")  # none: the range was kept
        out.append((total, b["request_ms"], b["draw_ms"], cert_ms, delay_ms))
    return np.array(out)


_ROUND_TRIP = """
const done = arguments[arguments.length - 1];
(async () => {
  const t = [];
  for (let i = 0; i < arguments[0]; i++) {
    const a = performance.now();
    await (await fetch('/favicon.ico', {cache: 'no-store'})).arrayBuffer();
    t.push(performance.now() - a);
  }
  done(t);
})();
"""


def measure(d, url: str, moves: int, shift: int = 0):
    """The moves' timings; ``shift`` slider steps added to every value, so that a second run
    asks for designs the server has not kept (it keeps each delay range it computed)."""
    d.get(url)
    _wait(d, "window.studio && window.studio.design !== null && window.studio.idle() && !window.studio.pendingCert")
    # target: distinct values each move (no cache of designs), across the certified edge
    targets = np.round(np.linspace(15.0, 45.0, moves) + 0.1 * shift, 1)
    tgt = _moves(d, "target_freq_hz", targets)
    _moves(d, "target_freq_hz", [25.0])
    zetas = np.round(np.linspace(0.5, 1.2, max(4, moves // 3)) + 0.01 * shift, 2)
    zeta = _moves(d, "target_zeta", zetas, with_cert=True)
    _moves(d, "target_zeta", [0.71], with_cert=True)
    # the floor: an empty request's round trip from the same page to the same server
    empty = np.array(d.execute_async_script(_ROUND_TRIP, moves))
    return tgt, zeta, empty


def main(n_load: int = 2, moves: int = 25) -> list[Row]:
    """The rows of the table: slider moves measured in the page, idle and beside ``n_load``
    CPU-bound processes."""
    if shutil.which("chromium") is None or shutil.which("chromedriver") is None:
        raise RuntimeError("bench_studio needs chromium and chromedriver (Debian: chromium, chromium-driver)")
    from rdht.twin import Bench, paper_bench

    folder = tempfile.mkdtemp(prefix="bench_studio.")
    Bench(paper_bench(1.5), seed=2).chirp(0.0, 100.0, 8.0, 0.5).to_csv(os.path.join(folder, "chirp.csv"))
    subprocess.run(
        [sys.executable, "-m", "rdht", "identify", "chirp.csv", "--save", "plant.json"],
        cwd=folder,
        check=True,
        capture_output=True,
    )
    proc, url = _start(folder)
    d = _browser()
    try:
        idle = measure(d, url, moves)
        with cpu_load(n=n_load):
            loaded = measure(d, url, moves, shift=1)
    finally:
        d.quit()
        proc.send_signal(signal.SIGINT)
        proc.wait(15)
        shutil.rmtree(folder, ignore_errors=True)
    (ti, zi, ei), (tl, zl, el) = idle, loaded

    def ms_row(name: str, idle_ms, loaded_ms, note: str = "", checked: bool = False) -> Row:
        # the page's numbers are ms; Row.scale shows the seconds as given, with unit "ms"
        target = f"<= {TARGET_MS:g} ms" if checked else ""
        row = Row(name, "ms", idle_ms * 1e-3, loaded_ms * 1e-3, target=target, note=note, scale=1e3)
        return check(row, TARGET_MS) if checked else row

    rows = [
        ms_row("baseline: an empty request's round trip (GET, 204)", ei, el),
        ms_row("target slider move -> everything redrawn", ti[:, 0], tl[:, 0], checked=True),
        Row("  ratio to the empty round trip", "x", ti[:, 0] / np.median(ei), tl[:, 0] / np.median(el)),
        ms_row("  of which the request (server compute)", ti[:, 1], tl[:, 1]),
        ms_row("  of which the drawing (to the next frame)", ti[:, 2], tl[:, 2]),
        ms_row(
            "target slider move -> delay range shown",
            ti[:, 4],
            tl[:, 4],
            note="the true delays the loop survives (a bracketing search of the stability edge, rdht tune's), "
            "asked after the plots and numbers are drawn",
        ),
        ms_row("damping slider move -> plots and numbers redrawn", zi[:, 0], zl[:, 0], checked=True),
        ms_row(
            "damping slider move -> certified shading redrawn",
            zi[:, 3],
            zl[:, 3],
            note="the certified set is rescanned for the new damping (about 150 robust indices), asked for "
            "after the plots are drawn",
        ),
    ]
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=25)
    ap.add_argument("--n-load", type=int, default=2)
    a = ap.parse_args()
    print_rows("rdht studio (headless Chromium, performance.now())", main(a.n_load, a.moves), n_load=a.n_load)
