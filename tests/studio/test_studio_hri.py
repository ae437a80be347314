"""The studio's interaction stability region is what ``rdht hri ctl.json --json`` reports for
the ctl.json studio saves: the same library calls, the same defaults (the design's predictor
model, the twin's output side at 150 cm, the elbow envelope, 40 x 40 points per inertia)."""

from __future__ import annotations

import json

from studio_fixtures import (  # noqa: F401 (pytest fixtures)
    browser_fixture,
    open_page,
    rdht,
    studio_fixture,
    wait_for,
)

FIELDS = {"target_freq_hz": 25, "target_zeta": 0.7071, "structure": "smith", "dt_ms": 1, "torque_limit_nm": 19.6}
REGION_KEYS = ("stiffness_nm_per_rad", "damping_nms_per_rad", "inertia_kgm2", "stable")


def _post(studio, path, body):
    from test_studio_server import request

    status, data = request(studio.port, "POST", path, body)
    assert status == 200, data
    return json.loads(data)


def test_the_endpoint_reports_what_rdht_hri_reports_for_the_saved_ctl(studio):
    saved = _post(studio, "/api/save", {"fields": FIELDS, "path": "hri_ctl.json", "force": True})
    assert "saved" in saved, saved
    got = _post(studio, "/api/hri", {"fields": FIELDS, "human": "elbow"})
    r = rdht(["hri", "hri_ctl.json", "--json"], cwd=studio.folder)
    assert r.returncode == 0, r.stderr
    want = json.loads(r.stdout)
    # ctl.json holds the design's numbers exactly (shortest round-trip decimals), so the same
    # calls on the same numbers give the same floats: compared exactly
    assert got["passive"] == want["passive"]
    assert got["min_real_part"] == want["min_real_part"]
    assert got["non_passive_band_hz"] == want["non_passive_band_hz"]
    assert [tuple(p[k] for k in REGION_KEYS) for p in got["stable_region"]] == [
        tuple(p[k] for k in REGION_KEYS) for p in want["stable_region"]
    ]
    assert got["human"] == want["human"] and len(got["stable_region"]) == 2 * 40 * 40


def test_an_unknown_human_is_one_sentence(studio):
    res = _post(studio, "/api/hri", {"fields": FIELDS, "human": "knee"})
    assert res == {"errors": {"human": "human must be elbow or wrist, got 'knee'"}}


def test_the_button_draws_the_region_at_the_first_inertia(studio, browser):
    open_page(browser, studio.url)
    browser.find_element("id", "hri-btn").click()
    wait_for(browser, "window.studio.hri !== null && document.getElementById('plot-hri') !== null")
    res = browser.execute_script("return window.studio.hri")
    j0 = res["stable_region"][0]["inertia_kgm2"]
    first = [p for p in res["stable_region"] if p["inertia_kgm2"] == j0]
    drawn = browser.execute_script(
        "return [...document.querySelectorAll('#plot-hri path[data-points]')]"
        ".map((p) => [p.getAttribute('data-label'), Number(p.getAttribute('data-points'))])"
    )
    n_stable = sum(p["stable"] for p in first)
    assert drawn == [[f"stable ({n_stable})", n_stable], [f"unstable ({len(first) - n_stable})", len(first) - n_stable]]
    assert n_stable > 0
    text = browser.find_element("id", "hri-status").text
    assert ("not passive" in text) == (not res["passive"]) and "elbow" in text
