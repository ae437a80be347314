"""The report's figures keep their legends off the curves: no drawn point of any line lies inside
a legend's box (the legends of the sweep, certificate and posture figures sit beside or below
the axes; the disturbance figure's inside, where the responses have decayed)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from rdht.control.tuning import target_model
from rdht.ident.frf import FrequencyResponse
from rdht.model.plant import PlantModel
from rdht.paper import beyond, figures
from rdht.paper import experiments as X
from rdht.twin import Bench, paper_bench

MODEL = PlantModel(freq_hz=32.7, zeta=0.089, delay_s=3.1e-3)


def _covered(fig) -> list[tuple[str, str]]:
    """(legend, line) pairs where a point of the line is drawn inside the legend's box."""
    # every artist placed as the file's drawing places it (a legend's "best" spot included), no
    # pixel rendered: positions are all the check reads
    fig.draw_without_rendering()
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend()] + list(fig.legends)
    out = []
    for leg in legends:
        box = leg.get_window_extent()
        for ax in fig.axes:
            for line in ax.get_lines():
                xy = line.get_transform().transform(np.column_stack(line.get_data()).astype(float))
                xy = xy[np.all(np.isfinite(xy), axis=1)]
                clip = ax.get_window_extent()  # points outside the axes are not drawn
                drawn = xy[
                    (xy[:, 0] >= clip.x0) & (xy[:, 0] <= clip.x1) & (xy[:, 1] >= clip.y0) & (xy[:, 1] <= clip.y1)
                ]
                inside = (
                    (drawn[:, 0] > box.x0) & (drawn[:, 0] < box.x1) & (drawn[:, 1] > box.y0) & (drawn[:, 1] < box.y1)
                )
                if np.any(inside):
                    out.append((leg.get_texts()[0].get_text(), str(line.get_label())))
    return out


def test_the_check_finds_a_legend_over_a_curve():
    # a legend placed on the curve's plateau must be reported, or the tests below prove nothing
    from rdht.paper.plots import new_figure

    fig = new_figure((4, 3))
    ax = fig.subplots()
    x = np.linspace(0, 1, 200)
    ax.plot(x, np.ones_like(x), label="flat")
    ax.set_ylim(0, 2)
    ax.legend(loc="center")
    assert _covered(fig) == [("flat", "flat")]


@pytest.fixture(scope="module")
def certificate():
    return beyond.identify_twin(Bench(paper_bench(1.5), seed=3), chirp_s=5.0, model=MODEL).certificate


def test_certificate_figure(certificate):
    assert _covered(beyond.robust_figure(certificate)) == []


def test_sweep_figure(certificate):
    f = np.arange(10.0, 42.6, 2.5)
    sweeps = {
        "smith": beyond.TwinSweep("smith", f, 1e-3 * np.exp(f / 8.0), np.ones_like(f), 42.5, 40.0),
        "filtered_smith": beyond.TwinSweep("filtered_smith", f, 1e-3 * (1 + f / 10), np.ones_like(f), np.nan, 42.5),
    }
    assert _covered(beyond.sweep_figure(sweeps, certificate)) == []


def test_disturbance_figure():
    dist = beyond.disturbance_comparison(Bench(paper_bench(1.5), seed=4, noise=False), MODEL)
    assert _covered(beyond.disturbance_figure(dist)) == []


def _frf(h, f):
    return FrequencyResponse(f, h, np.full(f.size, np.nan), np.ones(f.size, int))


def test_posture_figure():
    f = np.geomspace(1.0, 100.0, 60)
    h = target_model(MODEL, beyond.W_T_HZ, beyond.ZETA_T).frequency_response(f)
    post = {
        (st, k): {"frf_p": _frf(h * (1 + 0.05 * k), f), "frf_o": _frf(0.9 * h, f)}
        for st in beyond.STRUCTURES
        for k in (1, 2, 3)
    }
    assert _covered(beyond.posture_figure(post, MODEL)) == []


def test_fig9_sine_tracking():
    t = np.arange(16000) / 1000.0
    data = {}
    for amp, f in X.SINE_CASES:
        sp = amp * np.sin(2 * np.pi * f * t)
        run = SimpleNamespace(t_o=0.95 * sp, amplitude_ratio=0.95, phase_deg=-5.0)
        start = t.size - (1000 if f > 1 else 6000)
        data[(amp, f)] = SimpleNamespace(t_s=t, desired=sp, window=(start, t.size), open=run, closed=run)
    assert _covered(figures.fig9(data)) == []
