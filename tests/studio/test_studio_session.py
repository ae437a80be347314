"""The computations behind the studio page, against the library and closed forms."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from studio_fixtures import (  # noqa: F401 (pytest fixtures)
    measured_dir_fixture,
    rdht,
    studio_fixture,
    tune_json,
    working_folder,
)

from rdht.control import analysis, robust
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel
from rdht.studio import session


@pytest.fixture(scope="module")
def loaded(studio):
    """The computations behind the page: the served :class:`session.Studio` of
    ``rdht studio plant.json`` started in the measured folder (where the file's source log, a
    relative path, is found, as ``rdht tune --plant`` finds it)."""
    return studio.server.studio


FIELDS = {"target_freq_hz": 25, "target_zeta": 0.7071, "structure": "smith", "dt_ms": 1, "torque_limit_nm": 19.6}


@pytest.mark.parametrize(
    ("change", "field", "match"),
    [
        ({"target_freq_hz": "abc"}, "target_freq_hz", "must be a number"),
        ({"target_freq_hz": 0}, "target_freq_hz", r"must be > 0 Hz"),
        ({"target_freq_hz": 500}, "target_freq_hz", r"below the Nyquist frequency 500 Hz of dt = 1 ms"),
        ({"target_zeta": 0.05}, "target_zeta", r"must lie in \[0.1, 10\]"),
        ({"dt_ms": 2000}, "dt_ms", r"must lie in \[0.001, 1000\] ms"),
        ({"dt_ms": 0.001}, "dt_ms", r"delay line holds at most"),
        ({"torque_limit_nm": 0}, "torque_limit_nm", r"must lie in \(0, 1e\+09\] Nm"),
        ({"torque_limit_nm": math.inf}, "torque_limit_nm", "must be finite"),
        ({"structure": "pid"}, "structure", "must be one of smith, filtered_smith"),
        ({"target_zeta": True}, "target_zeta", "must be a number"),
    ],
)
def test_each_field_is_refused_with_its_reason(change, field, match):
    plant = PlantModel(32.0, 0.08, 0.05)  # 50 ms: 50000 samples at 1 us, beyond the delay line
    st, errors = session.parse_settings({**FIELDS, **change}, plant)
    assert st is None and set(errors) == {field}
    import re

    assert re.search(match, errors[field]), errors[field]


def test_settings_are_si(loaded):
    st, errors = session.parse_settings({**FIELDS, "dt_ms": "0.5"})
    assert errors == {} and st.dt_s == 0.5e-3 and st.target_freq_hz == 25.0


def test_the_design_is_the_librarys(loaded, measured_dir):
    st, _ = session.parse_settings(FIELDS)
    d = loaded.design(st)
    plant = loaded.plant(st.dt_s)
    ctl = TorqueController.design(plant, 25, 0.7071, design_only=True)
    f = np.asarray(d["bode"]["freq_hz"])
    cl = analysis.closed_loop_response(ctl, plant, f)
    np.testing.assert_allclose(d["bode"]["loop_mag_db"], 20 * np.log10(np.abs(cl)), atol=1e-8)  # rounded to 1e-9
    # G_t of (8) with the loop's delay: the sampled model's and half a sample for the hold
    gt = PlantModel(25, 0.7071, plant.delay_s + 0.5e-3).frequency_response(f)
    np.testing.assert_allclose(d["bode"]["target_mag_db"], 20 * np.log10(np.abs(gt)), atol=1e-8)
    # the steps: unit final value for the setpoint (within 1e-3 at the end of the record); the
    # input disturbance is rejected (integral action): shown to 1.5 x its 2 % settling time,
    # inside 2 % of its peak from that time on
    assert d["setpoint_step"]["y"][-1] == pytest.approx(1.0, abs=1e-3)
    yd = np.abs(d["disturbance_step"]["y"])
    settle_s = d["robustness"]["disturbance_settling_ms"] * 1e-3
    assert len(yd) == round(1.5 * settle_s / st.dt_s)
    assert np.all(yd[round(settle_s / st.dt_s) :] <= 0.02 * d["robustness"]["disturbance_peak_nm_per_nm"])
    # the setpoint step is T0 Md on the model: the ZOH-sampled target with the model's delay
    # up to the design's zeros (it places T0's poles at the target's, not its zeros): within
    # 2e-3 of the 1 Nm step (1.1e-3 on this plant)
    y = np.asarray(d["setpoint_step"]["y"])
    zoh = PlantModel(25, 0.7071, plant.delay_s).discretize(st.dt_s).simulate(np.ones(y.size))
    assert np.max(np.abs(y - zoh)) < 2e-3
    r = loaded.delay_range(st)
    assert r["delay_min_ms"] <= plant.delay_s * 1e3 <= r["delay_max_ms"]


@pytest.mark.parametrize(
    ("target_hz", "structure"), [(25.0, "smith"), (31.0, "smith"), (25.0, "filtered_smith"), (25.0, "auto")]
)
def test_the_delay_range_is_rdht_tunes(loaded, measured_dir, target_hz, structure):
    """The delay range the page shows once it arrives (asked apart from the design) is the one
    ``rdht tune`` reports for the chosen structure: the same search, to the last digit."""
    st, _ = session.parse_settings({**FIELDS, "target_freq_hz": target_hz, "structure": structure})
    r = loaded.delay_range(st)
    out = tune_json(
        measured_dir, "--target-freq-hz", f"{target_hz:g}", "--target-zeta", "0.7071", "--structure", structure
    )
    row = next(x for x in out["structures"] if x["structure"] == out["structure"] and "label" not in x)
    if out["structure_options"] not in ({}, {"freq_ratio": 1.2, "zeta": 0.5}):  # auto's per-plant F: its own row
        row = next(x for x in out["structures"] if "label" in x)
    assert r["delay_min_ms"] == row["delay_min_ms"] and r["delay_max_ms"] == row["delay_max_ms"]
    assert r["delay_searched_ms"] == row["delay_searched_ms"]
    assert r["stable_with_freq_error"] == out["robustness"]["stable_with_freq_error"]
    tau_ms = out["plant"]["delay_ms_sampled"]
    assert r["delay_max_ms"] == pytest.approx(tau_ms + out["robustness"]["delay_margin_plus_ms"], abs=1e-9)
    # a design's own answer does not wait for it, and names no delay range
    assert "delay_min_ms" not in loaded.design(st)["robustness"]
    # asked again (the slider moved back): the same dict, kept
    assert loaded.delay_range(st) == r


def test_the_certified_set_is_the_small_gain_test(loaded):
    """Inside every interval the index passes 1 / safety, just outside it fails; the first
    interval ends where robust.max_target says."""
    st, _ = session.parse_settings(FIELDS)
    cs = loaded.certified(st.target_zeta, st.dt_s, st.structure)
    m = loaded.source.measured
    model = loaded._cert_model(st.dt_s)
    dt = loaded._cert_dt(st.dt_s)

    def index(wt):
        return robust.robust_index(m.error, model, wt, st.target_zeta, dt, st.structure).index

    assert cs["intervals_hz"], cs
    for lo, hi in cs["intervals_hz"]:
        for wt in np.linspace(lo, hi, 7):
            assert index(wt) * robust.SAFETY <= 1.0
        if hi < cs["search_hz"][1] - 1:
            assert index(hi + 2 * session.CERT_RESOLUTION_HZ) * robust.SAFETY > 1.0
    mt = robust.max_target(m.error, model, st.target_zeta, dt, st.structure, search_hz=tuple(cs["search_hz"]))
    assert cs["intervals_hz"][0][1] == pytest.approx(mt.max_target_freq_hz, abs=2 * session.CERT_RESOLUTION_HZ)
    # the design then names it in its warning
    hi = cs["intervals_hz"][-1][1]
    st2, _ = session.parse_settings({**FIELDS, "target_freq_hz": hi + 5})
    kinds = [w["kind"] for w in loaded.design(st2)["warnings"]]
    assert "above_certified" in kinds


def _studio_in(folder, name="plant.json"):
    with working_folder(folder):  # where a version 1 file's source log (a relative path) is looked for
        return session.Studio(session.load_source(name))


def _as_version_1(plant_json: dict) -> dict:
    """The plant file as version 1 wrote it: no stored FRF."""
    d = dict(plant_json, version=1)
    del d["frf"]
    return d


def test_a_plant_file_certifies_from_the_frf_it_stores(loaded, measured_dir, tmp_path):
    """Without its log beside it: the same certificate, from the FRF inside the file."""
    (tmp_path / "plant.json").write_bytes((measured_dir / "plant.json").read_bytes())
    s = _studio_in(tmp_path)
    st, _ = session.parse_settings(FIELDS)
    got, ref = s.design(st)["certificate"], loaded.design(st)["certificate"]
    assert got["at_target"] == ref["at_target"] and "its stored FRF" in got["source"]
    assert s.certified(0.7071, 1e-3, "smith") == loaded.certified(0.7071, 1e-3, "smith")


def test_a_version_1_plant_file_needs_its_own_log(measured_dir, tmp_path):
    """A version 1 file (no stored FRF) certifies from its source log only while that is found
    and is the file it was identified from (its sha256); otherwise the page says why."""
    v1 = _as_version_1(json.loads((measured_dir / "plant.json").read_text()))
    (tmp_path / "plant.json").write_text(json.dumps(v1))
    st, _ = session.parse_settings(FIELDS)
    s = _studio_in(tmp_path)
    assert s.design(st)["certificate"] is None and s.certified(0.7071, 1e-3, "smith") is None
    assert "no certificate" in s.state()["source"]["notes"][0] and "not found" in s.source.notes[0]
    (tmp_path / "chirp.csv").write_bytes((measured_dir / "chirp.csv").read_bytes())
    s = _studio_in(tmp_path)
    assert s.design(st)["certificate"]["at_target"] is not None and s.state()["measured"] is not None
    with open(tmp_path / "chirp.csv", "a") as fh:
        fh.write("\n")  # the same data, another file: its sha256 differs
    s = _studio_in(tmp_path)
    assert s.source.measured is None and "sha256 differs" in s.source.notes[0]


def test_a_log_and_an_frf_file_load_like_identify(measured_dir, tmp_path):
    from rdht.ident.excitation import write_columns
    from rdht.ident.identify import identify_log

    src = session.load_source(str(measured_dir / "chirp.csv"))
    res = identify_log(str(measured_dir / "chirp.csv"), "T_d", "T_p", session.FIT_BAND_HZ)
    assert src.kind == "log" and src.plant_file.plant == res.fit.plant and src.measured.error is not None
    f = np.logspace(0, 2, 120)
    h = PlantModel(30.0, 0.1, 4e-3).frequency_response(f)
    write_columns(tmp_path / "frf.csv", {"freq_hz": f, "re": h.real, "im": h.imag, "coherence": np.full(f.size, 0.99)})
    s = session.Studio(session.load_source(str(tmp_path / "frf.csv")))
    assert s.source.kind == "frf" and s.source.plant_file.convention == "continuous"
    st, _ = session.parse_settings(FIELDS)
    d = s.design(st)
    # an exact FRF of a SOPDT plant: the fit is the plant, the certificate passes at 25 Hz
    assert s.source.plant_file.plant.freq_hz == pytest.approx(30.0, rel=1e-6)
    assert d["certificate"]["certified"]


def test_export_zip_is_deterministic(loaded):
    """The same design's archive twice, byte for byte: the studio's (kept per settings: the
    page's Export of these settings, when it ran before in this process, or built here) and one
    built afresh from the design (:func:`session.export_zip`, its FMU compiled again)."""
    st, _ = session.parse_settings(FIELDS)
    a, names = loaded.export_zip(st)
    b, names_b = session.export_zip(loaded.controller(st))
    assert a == b and names == names_b and "c/rdht_ctl.c" in names and any(n.startswith("st/") for n in names)
    # asked again: the kept archive, its names a list of the caller's own
    again, names_again = loaded.export_zip(st)
    assert again == a and names_again == names and names_again is not names


def test_an_export_is_kept_per_settings(loaded, monkeypatch):
    """Each settings' archive is its own design's (here C and Structured Text only: which
    archive is kept does not depend on what is inside it, and no FMU is compiled), kept for
    those settings only."""
    monkeypatch.setattr(session, "export_targets", lambda: ("c", "st"))
    fresh = session.Studio(loaded.source)  # nothing kept yet
    st, _ = session.parse_settings(FIELDS)
    st2, _ = session.parse_settings({**FIELDS, "torque_limit_nm": 7.5})  # another u_max in the code
    a = fresh.export_zip(st)
    b = fresh.export_zip(st2)
    assert a != b and len(fresh._exports) == 2
    assert a == session.export_zip(fresh.controller(st)) and b == session.export_zip(fresh.controller(st2))
    assert fresh.export_zip(st) == a and fresh._exports.hits == 1


def test_a_design_asked_again_is_the_one_computed_afresh(loaded):
    """A design asked again is the dict computed afresh for its settings, bit for bit, and
    the caller's own (changing it changes nothing kept); another target, or its certified set
    known since, gives a fresh design."""
    fresh = session.Studio(loaded.source)  # nothing kept, its certified set not scanned yet
    st, _ = session.parse_settings(FIELDS)
    first = fresh.design(st)
    assert first["certificate"]["set"] is None
    kp = first["gains"]["kp"]
    first["gains"]["kp"] = kp + 1.0
    first["bode"]["freq_hz"].clear()
    again = fresh.design(st)
    assert again == fresh._design(st, None) and again["gains"]["kp"] == kp and len(again["bode"]["freq_hz"]) > 0
    cs = fresh.certified(st.target_zeta, st.dt_s, st.structure)
    known = fresh.design(st)
    assert known["certificate"]["set"] == cs and known == fresh._design(st, cs)
    assert known["certificate"]["set"] is not cs  # the caller's own copy of it too
    st26, _ = session.parse_settings({**FIELDS, "target_freq_hz": 26})
    other = fresh.design(st26)
    assert other["gains"]["kp"] != known["gains"]["kp"] and other == fresh._design(st26, cs)
    assert fresh._designs.misses == 3 and fresh._designs.hits == 1


def test_a_poor_fit_warns_in_rdht_tunes_words(tmp_path):
    """An FRF whose coherence is low everywhere: identify keeps it only with --allow-poor-fit,
    and the page's warning is the sentence ``rdht tune --plant`` prints for that plant file."""
    from rdht.ident.excitation import write_columns

    f = np.logspace(0, 2, 150)
    h = PlantModel(30.0, 0.1, 4e-3).frequency_response(f)
    write_columns(tmp_path / "frf.csv", {"freq_hz": f, "re": h.real, "im": h.imag, "coherence": np.full(f.size, 0.5)})
    r = rdht(["identify", "frf.csv", "--allow-poor-fit", "--save", "poor.json"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = rdht(["tune", "--plant", "poor.json", "--target-freq-hz", "20", "--target-zeta", "0.7071"], cwd=tmp_path)
    tune_line = next(x for x in r.stderr.splitlines() if "fit marked poor" in x)
    s = _studio_in(tmp_path, "poor.json")
    st, _ = session.parse_settings({**FIELDS, "target_freq_hz": 20})
    poor = [w for w in s.design(st)["warnings"] if w["kind"] == "poor_fit"]
    assert len(poor) == 1 and tune_line == f"rdht: warning: {poor[0]['text']}"
    # started on the FRF file itself, the same verdict
    s2 = session.Studio(session.load_source(str(tmp_path / "frf.csv")))
    assert s2.source.fit_quality == "poor" and "coherence" in s2.source.reasons[0]
