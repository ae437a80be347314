"""The README's pictures of ``rdht studio``, taken in headless Chromium (Selenium):

    python -m rdht.studio._screenshots docs/

A twin chirp of the 150 cm bench is identified (``rdht identify --save plant.json``) in a
scratch folder, ``rdht studio plant.json`` serves it, and the page is shown as a user leaves
it: docs/studio.png (the paper's 25 Hz target pinned as the baseline, 30 Hz with the filtered
structure beside it, the twin run) and docs/studio_warning.png (a target above the certified
set).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time


def _wait(d, script: str, timeout: float = 120.0) -> None:
    end = time.monotonic() + timeout
    while not d.execute_script(f"return {script}"):
        if time.monotonic() > end:
            raise RuntimeError(f"timed out waiting for {script}")
        time.sleep(0.05)


def _settled(d) -> None:
    _wait(d, "window.studio.idle() && !window.studio.pendingCert")


def _type(d, field: str, value: str) -> None:
    from selenium.webdriver.common.keys import Keys

    el = d.find_element("id", field)
    el.clear()
    el.send_keys(value, Keys.ENTER)
    _settled(d)


def main(out_dir: str) -> None:
    """Take the README's pictures of the page into ``out_dir`` (see the module's description)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    from rdht.twin import Bench, paper_bench

    out_dir = os.path.abspath(out_dir)
    folder = tempfile.mkdtemp(prefix="studio_shots.")
    Bench(paper_bench(1.5), seed=2).chirp(0.0, 100.0, 8.0, 0.5).to_csv(os.path.join(folder, "chirp.csv"))
    run = [sys.executable, "-m", "rdht"]
    subprocess.run([*run, "identify", "chirp.csv", "--save", "plant.json"], cwd=folder, check=True)
    proc = subprocess.Popen(
        [*run, "studio", "plant.json", "--port", "0", "--no-browser"], cwd=folder, stdout=subprocess.PIPE, text=True
    )
    url = re.search(r"http://127\.0\.0\.1:\d+/", proc.stdout.readline()).group(0)
    opts = Options()
    opts.binary_location = shutil.which("chromium")
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1440,1130", "--hide-scrollbars"):
        opts.add_argument(a)
    d = webdriver.Chrome(options=opts, service=Service(shutil.which("chromedriver")))
    try:
        d.get(url)
        _wait(d, "window.studio && window.studio.design !== null")
        _settled(d)
        d.find_element("id", "pin-btn").click()
        _type(d, "target_freq_hz", "30")
        d.find_element("css selector", "#structure option[value='filtered_smith']").click()
        _settled(d)
        d.find_element("id", "twin-btn").click()
        _wait(d, "window.studio.twin !== null")
        time.sleep(0.3)
        d.save_screenshot(os.path.join(out_dir, "studio.png"))
        d.find_element("id", "unpin-btn").click()
        d.find_element("css selector", "#structure option[value='smith']").click()
        _settled(d)
        _type(d, "target_freq_hz", "45")
        _wait(d, "document.querySelector(\".warning[data-kind='above_certified']\")")
        time.sleep(0.3)
        d.save_screenshot(os.path.join(out_dir, "studio_warning.png"))
    finally:
        d.quit()
        proc.send_signal(signal.SIGINT)
        proc.wait(15)
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "docs")
