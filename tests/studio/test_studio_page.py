"""The studio page in headless Chromium: it loads a plant file, the sliders redraw plots and
numbers with the library's values, a target above the certified set warns, typed values out of
range are refused in place, Save writes the ctl.json ``rdht tune --save`` writes, Export the code
``rdht export`` generates."""

from __future__ import annotations

import math
import zipfile

import pytest
import studio_fixtures
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from studio_fixtures import (  # noqa: F401 (pytest fixtures)
    browser_fixture,
    measured_dir_fixture,
    open_page,
    rdht,
    settled,
    studio_fixture,
    type_over,
    wait_for,
)

from rdht.control import robust
from rdht.control.tuning import tune
from rdht.model.plantfile import load_plant


@pytest.fixture
def page(browser, studio):
    open_page(browser, studio.url)
    return browser


#: the text in column arguments[1] of the numbers table's row arguments[0], or null
CELL_JS = (
    "const tr = document.querySelector(`#numbers tr[data-row='${arguments[0]}']`);"
    "return tr ? tr.children[arguments[1]].textContent : null;"
)
#: the 'd' of the series drawn in colour arguments[1] in plot arguments[0], or null
PATH_D_JS = (
    "const p = document.querySelector(`#plot-${arguments[0]} path[stroke='${arguments[1]}']`);"
    "return p ? p.getAttribute('d') : null;"
)


def cell(driver, row: str, col: int = 1) -> str:
    return driver.execute_script(CELL_JS, row, col)


def path_d(driver, plot: str, color: str) -> str:
    """The 'd' of the series drawn in ``color`` in plot ``plot``."""
    return driver.execute_script(PATH_D_JS, plot, color)


def type_into(driver, field: str, value: str) -> None:
    """Type ``value`` over the field's text (:func:`studio_fixtures.type_over`) and press Enter,
    which fires the one "change" of the new value, as a user's typing does."""
    type_over(driver.find_element(By.ID, field), value, Keys.ENTER)
    settled(driver)


def _loads_with_the_plant_file(page, measured_dir):
    assert "plant.json" in page.find_element(By.ID, "source-label").text
    assert page.find_element(By.ID, "error").get_attribute("hidden") is not None
    pf = load_plant(measured_dir / "plant.json")
    assert f"w = {pf.plant.freq_hz:.3f} Hz" in page.find_element(By.ID, "plant-summary").text
    # every plot drew something; the measured FRF is there with its coherence
    for plot in ("plant_mag", "plant_phase", "cl_mag", "cl_phase", "sp_step", "d_step", "coherence", "d_mag"):
        n = page.execute_script(f"return document.querySelectorAll('#plot-{plot} path').length")
        assert n >= 1, plot
    assert path_d(page, "plant_mag", "#c0392b")  # measured points
    # a design's plots, redrawn on the settled page, each in its box's pixels (the widths are
    # read for the five before any is redrawn)
    widths = page.execute_script(
        "drawDesign();"
        "return ['cl_mag', 'cl_phase', 'd_mag', 'sp_step', 'd_step'].map((k) => studio.plots[k].svg)"
        ".map((s) => [s.viewBox.baseVal.width, Math.max(200, Math.round(s.clientWidth))])"
    )
    assert all(drawn == box for drawn, box in widths), widths
    # the numbers are rdht tune's for the defaults (25 Hz, 0.7071, smith, 1 ms)
    out = studio_fixtures.tune_json(
        measured_dir, "--target-freq-hz", "25", "--target-zeta", "0.7071", "--structure", "smith"
    )
    assert float(cell(page, "kp")) == pytest.approx(out["kp"], rel=1e-3)  # shown to 4 digits
    assert float(cell(page, "ki, 1/s")) == pytest.approx(out["ki"], rel=1e-3)
    lo, hi = cell(page, "true delay survived, ms").rstrip("+").split(" – ")
    s = next(x for x in out["structures"] if x["structure"] == "smith")
    assert float(lo) == pytest.approx(s["delay_min_ms"], abs=0.006)  # shown to 0.01 ms
    assert float(hi) == pytest.approx(s["delay_max_ms"], abs=0.006)
    assert page.find_elements(By.CSS_SELECTOR, ".warning") == []


def _moving_the_target_slider_updates_plots_and_numbers(page, measured_dir):
    # imported here: the pointer actions' modules are the one heavy part of selenium's
    # imports, and each test process collects this module whether it runs it or not
    from selenium.webdriver.common.action_chains import ActionChains

    kp0 = cell(page, "kp")
    bode0 = path_d(page, "cl_mag", "#1f5fa8")
    step0 = path_d(page, "sp_step", "#1f5fa8")
    slider = page.find_element(By.ID, "target_freq_hz-slider")
    n_timed = len(page.execute_script("return window.studio.timings"))
    # drag the thumb to the right, as a user does
    ActionChains(page).click_and_hold(slider).move_by_offset(30, 0).release().perform()
    settled(page)
    f = float(page.find_element(By.ID, "target_freq_hz").get_attribute("value"))
    assert f > 25.0
    assert cell(page, "kp") != kp0
    assert path_d(page, "cl_mag", "#1f5fa8") != bode0
    assert path_d(page, "sp_step", "#1f5fa8") != step0
    # the numbers are the library's design at the slider's value
    plant = load_plant(measured_dir / "plant.json").sampled_plant(1e-3)
    kp = tune(plant, f, 0.7071).to_parallel().kp
    assert float(cell(page, "kp")) == pytest.approx(kp, rel=1e-3)
    assert float(page.execute_script("return window.studio.design.settings.target_freq_hz")) == f
    # each move's redraw was timed in the page (performance.now(); the benchmark reports them)
    assert len(page.execute_script("return window.studio.timings")) > n_timed


def _a_target_above_the_certified_set_warns(page, measured_dir):
    out = studio_fixtures.tune_json(
        measured_dir, "--target-freq-hz", "25", "--target-zeta", "0.7071", "--structure", "smith"
    )
    top = out["robust"]["max_target_freq_hz"]  # rdht tune's certificate of the source log
    assert top is not None and 25 < top < 100
    wait_for(page, "document.querySelectorAll('#cert-track .cert-band').length > 0")
    # the shading: the first certified interval ends where rdht tune's maximum is
    bands = page.execute_script(
        "return [...document.querySelectorAll('#cert-track .cert-band')].map(b => [+b.dataset.lo, +b.dataset.hi])"
    )
    # both bisect to robust's 0.05 Hz resolution from different grids: within two steps
    assert bands[0][1] == pytest.approx(top, abs=0.1)
    type_into(page, "target_freq_hz", f"{top + 10:.1f}")
    wait_for(page, "document.querySelector(\".warning[data-kind='above_certified']\")")
    text = page.find_element(By.CSS_SELECTOR, ".warning[data-kind='above_certified']").text
    # naming what it was certified from as rdht tune does (the FRF plant.json stores)
    assert "above the certified set" in text and f"that {out['robust']['source']} gives" in text
    # the index shown is above 1 / safety: the small-gain test fails there
    idx = float(cell(page, "robust index at w_t").split(" ")[0])
    assert idx * robust.SAFETY > 1.0
    # back inside the set: the warning goes
    type_into(page, "target_freq_hz", "20")
    assert page.find_elements(By.CSS_SELECTOR, ".warning[data-kind='above_certified']") == []


def _a_target_at_the_plant_frequency_warns(page, measured_dir):
    pf = load_plant(measured_dir / "plant.json")
    type_into(page, "target_freq_hz", f"{math.ceil(pf.plant.freq_hz)}")
    text = page.find_element(By.CSS_SELECTOR, ".warning[data-kind='at_plant_frequency']").text
    assert "natural frequency" in text


#: each field, a value out of its range, the reason the page shows beside it, and a good value
REFUSED = [
    ("target_zeta", "20", r"target_zeta must lie in \[0.1, 10\], got 20", "0.8"),
    ("target_freq_hz", "600", r"below the Nyquist frequency 500 Hz", "22"),
    ("dt_ms", "0", r"dt_ms must lie in \[0.001, 1000\] ms, got 0", "1"),
    ("torque_limit_nm", "-1", r"torque_limit_nm must lie in \(0, 1e\+09\] Nm, got -1", "10"),
]


def _a_typed_value_out_of_range_is_refused_in_place(page):
    """Each field in turn, on one page: the refusal of each is undone by its good value (checked)
    before the next, so each starts from a page with no refused field, as on a fresh one."""
    import re

    for field, value, reason, good in REFUSED:
        before = page.execute_script("return JSON.stringify(window.studio.design.settings)")
        type_into(page, field, value)
        msg = page.find_element(By.ID, f"{field}-reason").text
        assert re.search(reason, msg), (field, msg)
        assert "bad" in page.find_element(By.ID, field).get_attribute("class"), field
        # nothing was redesigned
        assert page.execute_script("return JSON.stringify(window.studio.design.settings)") == before, field
        # a good value clears the refusal
        type_into(page, field, good)
        assert page.find_element(By.ID, f"{field}-reason").text == "", field


def _save_writes_the_ctl_json_rdht_tune_writes(page, measured_dir):
    type_into(page, "target_freq_hz", "30")
    type_into(page, "target_zeta", "0.8")
    page.find_element(By.CSS_SELECTOR, "#structure option[value='filtered_smith']").click()
    settled(page)
    field = page.find_element(By.ID, "save-path")
    type_over(field, "from_studio.json")
    page.find_element(By.ID, "save-btn").click()
    # the status names the file: an earlier write on this page may have left a "wrote" line
    wait_for(page, "/^wrote .*from_studio\\.json$/.test(document.getElementById('file-status').textContent)")
    r = rdht(
        [
            "tune",
            "--plant",
            "plant.json",
            "--target-freq-hz",
            "30",
            "--target-zeta",
            "0.8",
            "--structure",
            "filtered_smith",
            "--save",
            "from_tune.json",
        ],
        cwd=measured_dir,
    )
    assert r.returncode == 0, r.stderr
    # byte for byte: ctl.json carries no time stamp
    assert (measured_dir / "from_studio.json").read_bytes() == (measured_dir / "from_tune.json").read_bytes()


def _save_refuses_a_path_outside_the_folder(page, measured_dir, tmp_path):
    for name in ("../escape.json", str(tmp_path / "abs.json")):
        field = page.find_element(By.ID, "save-path")
        type_over(field, name)
        page.find_element(By.ID, "save-btn").click()
        wait_for(page, "document.getElementById('file-status').classList.contains('bad')")
        assert "outside" in page.find_element(By.ID, "file-status").text
        page.execute_script("document.getElementById('file-status').className = 'status'")
    assert not (measured_dir.parent / "escape.json").exists() and not (tmp_path / "abs.json").exists()


def _export_zips_the_code_rdht_export_generates(page, measured_dir):
    """C, Structured Text and the FMU, byte for byte what ``rdht export`` writes for the saved
    ctl.json (the FMU is named after it: ctl.json gives ctl.fmu)."""
    type_into(page, "target_freq_hz", "25")
    (measured_dir / "exported").mkdir(exist_ok=True)
    field = page.find_element(By.ID, "save-path")
    type_over(field, "exported/ctl.json")
    page.find_element(By.ID, "save-btn").click()
    wait_for(page, "/^wrote .*exported\\/ctl\\.json$/.test(document.getElementById('file-status').textContent)")
    page.find_element(By.ID, "export-btn").click()
    wait_for(page, "document.getElementById('file-status').textContent.includes('rdht_export.zip')", timeout=120)
    with zipfile.ZipFile(measured_dir / "rdht_export.zip") as zf:
        names = set(zf.namelist())
        assert {n.split("/")[0] for n in names} == {"c", "st", "fmu"}
        for target in ("c", "st", "fmu"):
            out = measured_dir / f"export_{target}"
            r = rdht(["export", "exported/ctl.json", "--target", target, "--out", str(out)], cwd=measured_dir)
            assert r.returncode == 0, r.stderr
            for p in out.iterdir():
                assert f"{target}/{p.name}" in names
                assert zf.read(f"{target}/{p.name}") == p.read_bytes(), p.name


def _pin_baseline_keeps_the_old_design_beside_the_new(page):
    type_into(page, "target_freq_hz", "25")
    kp25 = cell(page, "kp")
    page.find_element(By.ID, "pin-btn").click()
    type_into(page, "target_freq_hz", "20")
    assert cell(page, "kp", 2) == kp25 and cell(page, "kp", 1) != kp25
    assert path_d(page, "cl_mag", "#888")  # the baseline's curve, dashed
    page.find_element(By.ID, "unpin-btn").click()
    assert cell(page, "kp", 2) == ""


def _the_twin_runs_on_demand(page):
    type_into(page, "target_freq_hz", "25")
    page.find_element(By.ID, "twin-btn").click()
    wait_for(page, "window.studio.twin !== null", timeout=120)
    y = page.execute_script("return window.studio.twin.setpoint_step.y")
    assert path_d(page, "sp_step", "#e07000") and path_d(page, "d_step", "#e07000")
    # the twin follows the 1 Nm step (its integral action: no steady-state error beyond noise)
    tail = y[-100:]
    assert abs(sum(tail) / len(tail) - 1.0) < 0.05, sum(tail) / len(tail)


# Each test below loads one page (the ``page`` fixture) and runs several of the checks above on
# it in turn. A load is most of a browser test's cost (a new document: its scripts, the source's
# state, the first design and the certified set, drawn), and none of these checks needs a page no
# other check has touched: each sets every field it depends on itself (or reads the value it
# starts from off the page), and the checks that read what a fresh page shows come first.


def test_page_loads_with_the_plant_file_and_the_target_slider_redraws(page, measured_dir):
    """The page as it loads (the defaults' design, every plot drawn); then the target slider,
    dragged from the loaded 25 Hz, redraws the plots and numbers with the library's design."""
    _loads_with_the_plant_file(page, measured_dir)
    _moving_the_target_slider_updates_plots_and_numbers(page, measured_dir)


def test_targets_that_warn_and_values_that_are_refused(page, measured_dir):
    """A target above the certified set warns (the set as the loaded page shades it), and one
    at the plant frequency; typed values out of range are refused in place, each undone."""
    _a_target_above_the_certified_set_warns(page, measured_dir)
    _a_target_at_the_plant_frequency_warns(page, measured_dir)
    _a_typed_value_out_of_range_is_refused_in_place(page)


def test_save_and_export_write_what_the_cli_writes(page, measured_dir, tmp_path):
    """Save refuses paths outside the folder; Export (at the defaults) zips what ``rdht export``
    writes; Save writes the ctl.json ``rdht tune --save`` writes (other settings)."""
    _save_refuses_a_path_outside_the_folder(page, measured_dir, tmp_path)
    _export_zips_the_code_rdht_export_generates(page, measured_dir)
    _save_writes_the_ctl_json_rdht_tune_writes(page, measured_dir)


def test_pin_baseline_and_the_twin_on_demand(page):
    """A pinned baseline stays beside the new design until unpinned; the twin runs on demand."""
    _pin_baseline_keeps_the_old_design_beside_the_new(page)
    _the_twin_runs_on_demand(page)
