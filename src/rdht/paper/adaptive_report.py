"""The "Beyond the paper: adaptive predictor" section of ``rdht reproduce``: the paper's fixed
design against the adaptive Smith predictor (:mod:`rdht.control.adaptive`) on the twin's
changing-condition scenarios (:mod:`rdht.twin.scenarios`), with the estimates against the twin's
truth. One run per scenario on "ordinary setpoint activity" (no dither); the study
``studies/adaptive.py`` repeats them over 20 seeds.
"""

from __future__ import annotations

import math
import os

import numpy as np

from rdht.model.constants import PAPER_TARGET_FREQ_HZ as TARGET_HZ
from rdht.model.constants import PAPER_TARGET_ZETA as TARGET_ZETA

SCENARIOS = ("posture", "warmup", "delay-step")


def _runs(model, seed_for):
    from rdht.control.adaptive import AdaptSettings
    from rdht.control.controller import TorqueController
    from rdht.twin import scenarios as S
    from rdht.twin.adaptive_sim import ordinary_setpoint, run_scenario, tracking_error_rms

    ctl = TorqueController.design(model, TARGET_HZ, TARGET_ZETA)
    out = {}
    for name in SCENARIOS:
        sc = S.PRESETS[name]
        seed = seed_for(f"adaptive: {name}")
        sp = ordinary_setpoint(sc.duration_s, 1e-3, seed=seed % (2**32))
        fixed = run_scenario(sc, ctl, sp, seed=seed)
        adapt = run_scenario(sc, ctl, sp, seed=seed, adapt=AdaptSettings())
        t_est = np.array([r["t_s"] for r in adapt.rows])
        truths = [S.plant_truth(sc.params_at(max(0.0, t - 1.0))) for t in t_est]  # window centres
        end = sc.events[-1].t_s + sc.events[-1].ramp_s
        delay_end = S.plant_truth(sc.params_at(sc.duration_s)).delay_s
        out[name] = {
            "scenario": sc,
            "t_est": t_est,
            "est_freq": np.array([r["freq_hz"] for r in adapt.rows]),
            "est_delay_ms": np.array([r["delay_ms_sampled"] for r in adapt.rows]),
            "design_freq": np.array([r["design_freq_hz"] for r in adapt.rows]),
            "design_delay_ms": np.array([r["design_delay_ms_sampled"] for r in adapt.rows]),
            "true_freq": np.array([t.freq_hz for t in truths]),
            "true_delay_ms": np.array([t.delay_s * 1e3 for t in truths]),
            "rms_fixed": tracking_error_rms(fixed, TARGET_HZ, TARGET_ZETA, delay_end, end + 2.0),
            "rms_adaptive": tracking_error_rms(adapt, TARGET_HZ, TARGET_ZETA, delay_end, end + 2.0),
            "rms_sensed_fixed": tracking_error_rms(fixed, TARGET_HZ, TARGET_ZETA, delay_end, end + 2.0, "sensed"),
            "rms_sensed_adaptive": tracking_error_rms(adapt, TARGET_HZ, TARGET_ZETA, delay_end, end + 2.0, "sensed"),
            "max_u_adaptive": float(np.max(np.abs(adapt.u))),
            "max_u_fixed": float(np.max(np.abs(fixed.u))),
            "summary": adapt.summary,
            "change_end_s": end,
        }
    return out


def figure(runs: dict):
    """Per scenario, the estimated frequency and delay and the installed design's against the
    twin's truth, over time."""
    from rdht.paper.plots import new_figure

    fig = new_figure((10, 8))
    axes = fig.subplots(len(runs), 2, squeeze=False)
    for i, (name, r) in enumerate(runs.items()):
        a, b = axes[i]
        a.plot(r["t_est"], r["true_freq"], "k-", label="twin (truth)")
        a.plot(r["t_est"], r["est_freq"], ".", label="estimate")
        a.step(r["t_est"], r["design_freq"], where="post", label="installed design")
        a.set_ylabel(f"{name}\nfrequency, Hz")
        b.plot(r["t_est"], r["true_delay_ms"], "k-", label="twin (truth)")
        b.plot(r["t_est"], r["est_delay_ms"], ".", label="estimate")
        b.step(r["t_est"], r["design_delay_ms"], where="post", label="installed design")
        b.set_ylabel("delay (sampled), ms")
        if i == 0:
            a.legend(fontsize=7)
    axes[-1][0].set_xlabel("time, s")
    axes[-1][1].set_xlabel("time, s")
    fig.suptitle("Adaptive Smith predictor on the twin's scenarios: estimates against the truth")
    fig.tight_layout()
    return fig


def section(ctx):
    """The section (hook :data:`rdht.paper.reproduce.BEYOND_THE_PAPER`)."""
    from rdht.paper.experiments import stream_seed
    from rdht.paper.plots import save
    from rdht.paper.section import Section

    model = ctx.results.design_plant
    runs = _runs(model, lambda name: stream_seed(ctx.cfg.seed, name))
    save(figure(runs), os.path.join(ctx.out_dir, "beyond_adaptive.png"))
    rows = [
        "| scenario | RMS T_p - G_t r, sensed, fixed (Nm) | adaptive (Nm) | lower by | measured: lower by | "
        "frequency error at the end | delay error at the end (samples) | updates / fallbacks / rejected | "
        "largest command (fixed / adaptive, Nm) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    metrics = {}
    for name, r in runs.items():
        fe = r["est_freq"][-1] / r["true_freq"][-1] - 1.0
        de = (r["est_delay_ms"][-1] - r["true_delay_ms"][-1]) / 1.0  # 1 ms sample period
        s = r["summary"]
        red = 1.0 - r["rms_adaptive"] / r["rms_fixed"]
        red_sensed = 1.0 - r["rms_sensed_adaptive"] / r["rms_sensed_fixed"]
        rows.append(
            f"| {name} | {r['rms_sensed_fixed']:.4g} | {r['rms_sensed_adaptive']:.4g} | {100 * red_sensed:.0f} % | "
            f"{100 * red:.0f} % | {100 * fe:+.1f} % | "
            f"{de:+.2f} | {s['updates']} / {s['fallbacks']} / {s['rejected']} | "
            f"{r['max_u_fixed']:.2f} / {r['max_u_adaptive']:.2f} |"
        )
        metrics[name] = {
            "rms_fixed_nm": r["rms_fixed"],
            "rms_adaptive_nm": r["rms_adaptive"],
            "reduction": red,
            "rms_sensed_fixed_nm": r["rms_sensed_fixed"],
            "rms_sensed_adaptive_nm": r["rms_sensed_adaptive"],
            "reduction_sensed": red_sensed,
            "final_freq_error": fe,
            "final_delay_error_samples": de,
            "updates": s["updates"],
            "fallbacks": s["fallbacks"],
            "rejected": s["rejected"],
            "cpu_s": s["cpu_s"],
            "max_command_fixed_nm": r["max_u_fixed"],
            "max_command_adaptive_nm": r["max_u_adaptive"],
        }
    notes = (
        f"The paper's design (target {TARGET_HZ:g} Hz on the run's design model, "
        f"{model.freq_hz:.2f} Hz, {model.delay_s * 1e3:.2f} ms) fixed, and adaptive: a two-stage "
        "closed-loop estimate through the setpoint (window 2 s, every 0.5 s), a new design at the same "
        "target installed bumplessly only when the robustness certificate holds on the estimate with "
        "its uncertainty, successive windows on the same plant combined. RMS from 2 s after the change to "
        "the end, on the sensed T_p (the measured T_p less the sensors' random noise, which no controller "
        "can track and which is a floor for both on the measured T_p, also given). Truth: the linearised "
        "twin's fit at each window's centre.",
        "\n".join(rows),
        "A fixed design above 1 Nm RMS is a limit cycle (the warm-up's lower, less damped plant against "
        "the predictor's model); the adaptive loop's largest command stays that of the setpoint. "
        "Over 20 seeds and every scenario: `python studies/adaptive.py`.",
    )
    if not all(math.isfinite(m["rms_adaptive_nm"]) for m in metrics.values()):  # pragma: no cover
        raise RuntimeError("an adaptive run gave no tracking figure")
    return Section(
        key="beyond_adaptive",
        title="Beyond the paper: adaptive predictor",
        figures=("beyond_adaptive.png",),
        captions=(
            "Adaptive predictor on the posture, warm-up and delay-step scenarios: frequency and delay "
            "estimates against the twin's truth, and the design installed",
        ),
        notes=notes,
        metrics=metrics,
    )
