"""structure="auto": the per-plant F and its choice, never less robust than the paper's loop;
rdht tune's --structure auto / filtered_smith warning / --force rule, and the certificate's
certified target intervals."""

import functools
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from rdht.cli import main
from rdht.control import analysis, robust, structures
from rdht.control.controller import TorqueController
from rdht.control.tuning import tune_discrete
from rdht.model.plant import PlantModel

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from test_robust import measured, pair_plant

DT = 1e-3
# (plant, target): the paper's, and the plants where the old rule was less robust
CASES = [
    (PlantModel(32.02, 0.0831, 3.25e-3), 25.0),
    (PlantModel(36.5, 0.065, 2.8e-3), 22.0),
    (PlantModel(20.0, 0.15, 4.5e-3), 10.0),
    (PlantModel(31.8, 0.1, 2.8e-3), 8.0),
]


@functools.cache
def _design(plant, f_t, structure="smith"):
    """The design-only controller for a case, designed once for the tests that read it (they
    only read it: no step, no retune)."""
    return TorqueController.design(plant, f_t, 0.7071, dt=DT, structure=structure, design_only=True)


@functools.cache
def _case_robustness(plant, f_t, structure="smith"):
    return _robustness(_design(plant, f_t, structure), plant, f_t)


def _robustness(ctl, plant, f_t):
    return structures.robustness(ctl.pid, ctl.config.error_filter, plant, target_freq_hz=f_t)


@pytest.mark.parametrize("plant,f_t", CASES)
def test_auto_is_never_less_robust_than_smith_and_settles_no_slower(plant, f_t):
    auto, smith = _design(plant, f_t, "auto"), _design(plant, f_t)
    ra, rs = _case_robustness(plant, f_t, "auto"), _case_robustness(plant, f_t)
    # the delay edges to the scan's 1e-5 s tolerance of the choice
    assert ra.delay_max_s >= rs.delay_max_s - 1e-5 and ra.delay_min_s <= rs.delay_min_s + 1e-5
    assert (ra.stable_freq_minus_10 or not rs.stable_freq_minus_10) and (
        ra.stable_freq_plus_10 or not rs.stable_freq_plus_10
    )
    (am, ap), (sm, sp) = analysis.frequency_margins(auto), analysis.frequency_margins(smith)
    assert am <= sm and ap >= sp  # the frequency range smith survives, on the same 2 % grid
    n = 1500
    ya, _ = structures.disturbance_step(auto.pid, auto.config.error_filter, plant.discretize(DT), n)
    ys, _ = structures.disturbance_step(smith.pid, smith.config.error_filter, plant.discretize(DT), n)

    def settle(y):
        out = np.nonzero(np.abs(y) > 0.02 * np.max(np.abs(y)))[0]
        return out[-1]

    assert settle(ya) <= settle(ys)
    choice = auto.structure_choice
    assert choice["structure"] == auto.structure and choice["reason"]
    if auto.structure == "smith":
        assert "smith kept" in choice["reason"]


def test_auto_keeps_the_papers_loop_where_no_F_is_as_robust():
    """36.5 Hz, zeta 0.065, 22 Hz target: the old rule survives 0-12 ms against smith's 0-21 ms
    (the issue's first row); no F of the grid is as robust, so auto keeps smith and says why."""
    plant, f_t = CASES[1]
    assert _case_robustness(plant, f_t, "filtered_smith").delay_max_s < _case_robustness(plant, f_t).delay_max_s - 5e-3
    auto = _design(plant, f_t, "auto")
    assert auto.structure == "smith" and "less robust than smith" in auto.structure_choice["reason"]


def test_auto_on_a_measured_frf_is_no_less_robust_there():
    """With a certificate, every candidate chosen has an index on the measured FRF no larger
    than smith's (a pair 45/55 Hz the model misses)."""
    true = pair_plant(45.0, 55.0)
    frf = measured(true, seed=2)
    from rdht.ident.fit import fit_sopdt

    fit = fit_sopdt(frf, (1.0, 80.0), model="sampled")
    cert = robust.certify(frf, fit.model_response(frf.freq_hz), fit.plant, 0.7071, DT, target_freq_hz=20.0)
    from rdht.control import controller as C

    C._CHOICES.clear()  # the kept choices' counts below start here
    ctl = TorqueController.design(fit.plant, 20.0, 0.7071, dt=DT, structure="auto", certificate=cert, design_only=True)
    pid = tune_discrete(fit.plant, 20.0, 0.7071, DT)
    mine = robust.filter_index(cert.error, fit.plant, pid, ctl.config.error_filter, DT)
    smiths = robust.filter_index(cert.error, fit.plant, pid, structures.ErrorFilter(), DT)
    assert mine <= smiths
    # filter_index of smith is the certificate's own index at the target
    assert smiths == pytest.approx(cert.design("smith").at_target.index, rel=1e-12)
    assert "index on the measured FRF" in ctl.structure_choice["reason"]
    # the choice is kept with its certificate's model error in the key: the same design with
    # the certificate is the kept one, without it another (the model alone) is chosen
    kept = C._CHOICES.hits, C._CHOICES.misses
    again = TorqueController.design(
        fit.plant, 20.0, 0.7071, dt=DT, structure="auto", certificate=cert, design_only=True
    )
    assert again.structure_choice == ctl.structure_choice and C._CHOICES.hits == kept[0] + 1
    plain = TorqueController.design(fit.plant, 20.0, 0.7071, dt=DT, structure="auto", design_only=True)
    assert C._CHOICES.misses == kept[1] + 1 and "index on the measured FRF" not in plain.structure_choice["reason"]


def test_certified_intervals_hold_exactly_the_certified_targets():
    true = pair_plant(70.0, 85.0)
    frf = measured(true, seed=3)
    from rdht.ident.fit import fit_sopdt

    fit = fit_sopdt(frf, (1.0, 80.0), model="sampled")
    err = robust.model_error(frf, fit.model_response(frf.freq_hz))
    for structure in ("smith", "filtered_smith"):
        mt = robust.max_target(err, fit.plant, 0.7071, DT, structure=structure, search_hz=(1.0, 120.0))
        if not mt.intervals:
            continue
        assert mt.max_target_freq_hz == mt.intervals[0][1]
        for x in np.arange(1.0, 120.0, 0.73):  # off the scan's grid
            inside = mt.certifies(float(x))
            ok = robust._feasible(fit.plant, float(x), 0.7071, DT, structure) and (
                robust.robust_index(err, fit.plant, float(x), 0.7071, DT, structure).index * mt.safety <= 1.0
            )
            # the intervals' ends are bisected to 0.05 Hz: a point that near an end may differ
            near_end = any(min(abs(x - a), abs(x - b)) < 0.06 for a, b in mt.intervals)
            assert inside == ok or near_end, (structure, x, mt.intervals)


def _frf_file(path, true, seed):
    frf = measured(true, seed=seed)
    lines = ["freq_hz,re,im,coherence"]
    coh = np.broadcast_to(frf.coherence, frf.freq_hz.shape)
    lines += [
        f"{float(f)!r},{float(h.real)!r},{float(h.imag)!r},{float(c)!r}"
        for f, h, c in zip(frf.freq_hz, frf.response, coh, strict=True)
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


# the pair the fit misses leaves a residual above the fit-quality gate's: certified all the same
TUNE = [
    "tune",
    "--freq-hz",
    "31.8",
    "--zeta",
    "0.1",
    "--delay-ms",
    "3.3",
    "--target-zeta",
    "0.7071",
    "--allow-poor-fit",
]


def test_tune_refuses_to_save_outside_the_certified_targets(tmp_path, capsys):
    frf = _frf_file(tmp_path / "frf.csv", pair_plant(45.0, 55.0), 2)
    out = tmp_path / "ctl.json"
    assert main([*TUNE, "--target-freq-hz", "40", "--frf", str(frf), "--save", str(out)]) == 2
    err = capsys.readouterr().err
    assert "not saved" in err and "certifies" in err and "--force" in err and not out.exists()
    assert main([*TUNE, "--target-freq-hz", "40", "--frf", str(frf), "--save", str(out), "--force"]) == 0
    assert out.exists()
    # inside: saved without --force, and --json reports the intervals per structure
    out.unlink()
    capsys.readouterr()
    assert main([*TUNE, "--target-freq-hz", "15", "--frf", str(frf), "--save", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert out.exists() and d["refused_without_force"] is None
    sets = {row["structure"]: row["certified_target_freq_hz"] for row in d["structures"]}
    assert any(a <= 15 <= b for a, b in sets["smith"])
    assert d["robust"]["certified_target_freq_hz"] == sets["smith"]


def test_tune_refuses_to_save_a_target_above_the_models_robust_maximum(tmp_path, capsys):
    """The reproducer: 60 Hz on the paper's plant is unstable with the plant 10 % slower; it was
    saved with a warning and ran into the torque limit."""
    out = tmp_path / "ctl60.json"
    argv = ["tune", "--freq-hz", "32.02", "--zeta", "0.0831", "--delay-ms", "3.75", "--target-zeta", "0.7071"]
    assert main([*argv, "--target-freq-hz", "60", "--save", str(out)]) == 2
    err = capsys.readouterr().err
    assert "model's robust maximum" in err and not out.exists() and err.count("\n") == 1
    top = float(err.split("robust maximum ")[1].split(" Hz")[0])
    # the maximum named is the edge: designs just below it are robust, at 60 Hz not
    for f, ok in ((top - 0.1, True), (60.0, False)):
        ctl = TorqueController.design(PlantModel(32.02, 0.0831, 3.25e-3), f, 0.7071, design_only=True)
        slow = PlantModel(32.02 * 0.9, 0.0831, 3.25e-3)
        fast = PlantModel(32.02 * 1.1, 0.0831, 3.25e-3)
        assert (analysis.is_stable(ctl, slow) and analysis.is_stable(ctl, fast)) == ok
    assert main([*argv, "--target-freq-hz", "60", "--save", str(out), "--force"]) == 0 and out.exists()
    assert main([*argv, "--target-freq-hz", "25", "--save", str(tmp_path / "ok.json")]) == 0


def test_tune_auto_prints_and_stores_its_choice(tmp_path, capsys):
    # what is printed and stored does not depend on the plant: the paper's at 5 Hz keeps smith
    # after 3 candidates (the 36.5 Hz plant, which tries 24, is chosen for in
    # test_auto_keeps_the_papers_loop_where_no_F_is_as_robust)
    out = tmp_path / "ctl.json"
    argv = ["tune", "--freq-hz", "32.02", "--zeta", "0.0831", "--delay-ms", "3.75", "--target-freq-hz", "5"]
    assert main([*argv, "--target-zeta", "0.7071", "--structure", "auto", "--save", str(out)]) == 0
    text = capsys.readouterr().out
    assert "structure auto:" in text and "smith kept" in text
    d = json.loads(out.read_text())
    assert d["structure"] == "smith" and d["structure_choice"]["requested"] == "auto"
    assert TorqueController.load(out, design_only=True).structure_choice == d["structure_choice"]


def test_tune_filtered_smith_gives_what_was_asked_and_warns_when_less_robust(capsys):
    argv = ["tune", "--freq-hz", "36.5", "--zeta", "0.065", "--delay-ms", "3.3", "--target-freq-hz", "22"]
    assert main([*argv, "--target-zeta", "0.8", "--structure", "filtered_smith", "--json"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert d["structure"] == "filtered_smith" and d["structure_options"] == {}
    assert "less robust than smith" in cap.err
    # the paper's plant: filtered_smith is no less robust there, no warning
    assert (
        main(
            [
                "tune",
                "--freq-hz",
                "32.02",
                "--zeta",
                "0.0831",
                "--delay-ms",
                "3.75",
                "--target-freq-hz",
                "25",
                "--target-zeta",
                "0.7071",
                "--structure",
                "filtered_smith",
            ]
        )
        == 0
    )
    assert "less robust" not in capsys.readouterr().err


def test_auto_refuses_options_and_math_is_finite():
    plant = PlantModel(32.02, 0.0831, 3.25e-3)
    from rdht._validate import InputError

    with pytest.raises(InputError, match="chooses its own options"):
        TorqueController.design(plant, 25.0, 0.7071, structure="auto", structure_options={"zeta": 0.5})
    ch = structures.choose_structure(plant, tune_discrete(plant, 25.0, 0.7071, DT), 25.0)
    assert all(math.isfinite(c.disturbance_peak) for c in ch.candidates)


def test_tune_auto_certifies_the_per_plant_F_it_chose(tmp_path, capsys):
    """With a measured FRF, a per-plant F (options other than the rule's) gets its own
    certified set: the intervals are those of max_target with its options, on the same error."""
    frf = _frf_file(tmp_path / "frf.csv", pair_plant(45.0, 55.0), 2)
    assert main([*TUNE, "--target-freq-hz", "20", "--frf", str(frf), "--structure", "auto", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    opts = d["structure_options"]
    assert d["structure"] == "filtered_smith" and opts != {"freq_ratio": 1.2, "zeta": 0.5}
    assert d["robust"]["structure_options"] == opts
    rule = next(r for r in d["structures"] if r["structure"] == "filtered_smith" and "label" not in r)
    assert d["robust"]["certified_target_freq_hz"] != rule["certified_target_freq_hz"]
    assert any(a <= 20 <= b for a, b in d["robust"]["certified_target_freq_hz"])


def test_a_kept_structure_choice_is_the_fresh_one_and_another_input_is_chosen_afresh():
    """structure="auto"'s choice is kept by content: a second design gets, field for field, what
    choose_structure computes afresh (the same record in the controller); another target is
    chosen again (a certificate keys apart too: test_auto_on_a_measured_frf_is_no_less_robust_there)."""
    from rdht.control import controller as C

    plant, f_t = CASES[0]
    C._CHOICES.clear()
    first = TorqueController.design(plant, f_t, 0.7071, dt=DT, structure="auto", design_only=True)
    again = TorqueController.design(plant, f_t, 0.7071, dt=DT, structure="auto", design_only=True)
    assert (C._CHOICES.misses, C._CHOICES.hits) == (1, 1)
    fresh = structures.choose_structure(plant, tune_discrete(plant, f_t, 0.7071, DT), f_t)
    assert first.structure_choice == again.structure_choice == fresh.to_dict()
    assert again.coefficients == first.coefficients and again.structure_options == fresh.options
    other = TorqueController.design(plant, 5.0, 0.7071, dt=DT, structure="auto", design_only=True)
    assert (C._CHOICES.misses, C._CHOICES.hits) == (2, 1)
    assert other.structure_choice != first.structure_choice
