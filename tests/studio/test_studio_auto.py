"""Structure "auto" in studio: the page offers it, shows what it chose and why, and Save writes
what ``rdht tune --plant SOURCE --structure auto --save`` writes (chosen on the measured FRF)."""

from __future__ import annotations

import json

import pytest
from studio_fixtures import (  # noqa: F401 (pytest fixtures)
    browser_fixture,
    measured_dir_fixture,
    open_page,
    settled,
    studio_fixture,
    tune_saved,
    wait_for,
)
from test_studio_server import request

FIELDS = {"target_freq_hz": 25, "target_zeta": 0.7071, "structure": "auto", "dt_ms": 1, "torque_limit_nm": 19.6}


# 25 Hz: auto keeps the rule's F; 30 and 45 Hz: a per-plant F, certified with its own options
@pytest.mark.parametrize("target_hz", [25, 30, 45])
def test_auto_designs_and_saves_what_tune_auto_saves(studio, measured_dir, target_hz):
    fields = {**FIELDS, "target_freq_hz": target_hz}
    status, data = request(studio.port, "POST", "/api/design", {"fields": fields})
    d = json.loads(data)
    assert status == 200 and "errors" not in d, d
    assert d["settings"]["structure"] == "auto"
    choice = d["structure_choice"]
    assert choice["requested"] == "auto" and choice["structure"] == d["structure"] and choice["reason"]
    name = f"auto_studio_{target_hz}.json"
    status, data = request(studio.port, "POST", "/api/save", {"fields": fields, "path": name})
    res = json.loads(data)
    # the arguments (and their order) of test_the_delay_range_is_rdht_tunes: one run for both
    r, tuned = tune_saved(
        measured_dir, "--target-freq-hz", f"{target_hz:g}", "--target-zeta", "0.7071", "--structure", "auto"
    )
    if r.returncode == 2:  # refused by both, for the same reason
        reason = r.stderr.strip().splitlines()[-1].removesuffix("; --force saves it anyway")
        assert res == {"error": reason + "; tick 'save anyway' to save it anyway"}
        assert not (measured_dir / name).exists()
        return
    assert r.returncode == 0, r.stderr
    assert "saved" in res, res
    saved = (measured_dir / name).read_bytes()
    assert saved == tuned.read_bytes()
    # the page's choice is the file's
    assert json.loads(saved)["structure_choice"] == choice


def test_the_page_offers_auto_and_shows_its_choice(studio, browser):
    open_page(browser, studio.url)
    choices = browser.execute_script("return [...document.getElementById('structure').options].map(o => o.value)")
    assert "auto" in choices
    browser.execute_script(
        "const s = document.getElementById('structure'); s.value = 'auto'; s.dispatchEvent(new Event('change'))"
    )
    wait_for(browser, "window.studio.design && window.studio.design.settings.structure === 'auto'")
    settled(browser)
    d = browser.execute_script("return window.studio.design")
    text = browser.find_element("id", "structure-choice").text
    assert text == f"auto chose {d['structure']}: {d['structure_choice']['reason']}"
