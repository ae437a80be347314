"""Beyond the paper: coupled stability with a human. The report section of ``rdht reproduce``
(the port impedance, the stable region over the human envelopes, the Z-width, the twin's check
points) and the figure of ``rdht hri --plot``: drawing and prose only, the numbers come from
:mod:`rdht.control.interaction` and :mod:`rdht.twin.hri`."""

from __future__ import annotations

import math
import os

import numpy as np

from rdht.control import interaction
from rdht.control.controller import TorqueController
from rdht.control.tuning import KbPid
from rdht.model.constants import (
    MOTOR_PEAK_TORQUE_NM,
    PAPER_PRINTED_GAINS_150,
    PAPER_TARGET_FREQ_HZ,
    PAPER_TARGET_ZETA,
    SAMPLE_PERIOD_S,
)
from rdht.model.plant import PlantModel
from rdht.paper.plots import new_figure, save
from rdht.twin import human
from rdht.twin.hri import check_arms, hri_chirp, output_side

TARGET_FREQ_HZ, TARGET_ZETA = PAPER_TARGET_FREQ_HZ, PAPER_TARGET_ZETA
# the twin check: the elbow's least inertia (the least stable), stiffness and damping across the
# envelope's unstable corner
CHECK_STIFFNESS = (40.0, 60.0, 80.0, 100.0, 115.0, 130.0)
CHECK_DAMPING = (0.05, 0.1, 0.15, 0.2)
CHECK_INERTIA = 0.04
# the onset's tolerance (relative, in stiffness) and the port FRF's (median relative difference
# of model and measurement over the coherent band): the model lumps the distributed line
ONSET_RTOL = 0.10
PORT_MATCH_RTOL = 0.25


def plot_report(report: interaction.InteractionReport, path) -> None:
    """``rdht hri --plot``: the stable region per inertia (and the port's effective damping
    when the report has it)."""
    fig = region_figure(report.region, report.envelope.name, report.passivity)
    save(fig, path)


def region_figure(region, name: str, pas: interaction.Passivity | None = None):
    """The stable (green) and unstable (red) arms of ``region``, one panel per inertia, and the
    port's effective damping over frequency beside them when ``pas`` is given."""
    js = sorted({p.inertia_kgm2 for p in region})
    n = len(js) + (1 if pas is not None else 0)
    fig = new_figure((4.2 * n, 3.6))
    axes = [fig.add_subplot(1, n, i + 1) for i in range(n)]
    for ax, j in zip(axes, js, strict=False):
        pts = [p for p in region if p.inertia_kgm2 == j]
        k = np.array([p.stiffness_nm_per_rad for p in pts])
        b = np.array([p.damping_nms_per_rad for p in pts])
        ok = np.array([p.stable for p in pts])
        ax.scatter(k[ok], b[ok], s=6, c="tab:green", label="stable")
        ax.scatter(k[~ok], b[~ok], s=10, c="tab:red", marker="x", label="unstable")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("arm stiffness (Nm/rad)")
        ax.set_ylabel("arm damping (Nm s/rad)")
        ax.set_title(f"{name}, J = {j:g} kg m^2", fontsize=9)
        ax.legend(fontsize=7, loc="lower right")
    if pas is not None:
        ax = axes[-1]
        ax.semilogx(pas.freq_hz, pas.effective_damping, color="k")
        ax.axhline(0, color="0.5", lw=0.8)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("effective damping (Nm s/rad)")
        ax.set_title("port passivity", fontsize=9)
    fig.tight_layout()
    return fig


PAPER = "paper's printed gains"


def designs(model) -> dict:
    """Both structures designed by (7) on the sampled ``model``, and the paper's own design: its
    printed 150 cm gains (kb-form (6), Tustin) with Table I's plant as the predictor's model."""
    out = {
        s: TorqueController.design(
            model,
            target_freq_hz=TARGET_FREQ_HZ,
            target_zeta=TARGET_ZETA,
            dt=SAMPLE_PERIOD_S,
            torque_limit=MOTOR_PEAK_TORQUE_NM,
            structure=s,
        )
        for s in TorqueController.structures
    }
    table1 = PlantModel.from_table1(150)  # its delay in the sampled convention at 1 ms
    out[PAPER] = TorqueController(
        KbPid(**PAPER_PRINTED_GAINS_150), model=table1, dt=SAMPLE_PERIOD_S, torque_limit=MOTOR_PEAK_TORQUE_NM
    )
    return out


def _fig_port(f, models, meas_f, meas_z, path, model_at_chirp=None):
    fig = new_figure((9, 3.6))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    colors = {"smith": "tab:red", "filtered_smith": "tab:blue", PAPER: "tab:orange", "open loop": "0.4"}
    for name, (z0, eff) in models.items():
        ax1.loglog(f, np.abs(z0), color=colors[name], label=f"model, {name}")
        ax2.semilogx(f, eff, color=colors[name], label=f"model, {name}")
    ax1.loglog(meas_f, np.abs(meas_z), "k.", ms=2, label="twin, hri-chirp (smith)")
    ax2.semilogx(meas_f, meas_z.real, "k.", ms=2, label="twin: Re Z, smith")
    if model_at_chirp is not None:
        ax1.loglog(meas_f, np.abs(model_at_chirp), "r--", lw=0.8, label="model, fundamental Z, smith")
        ax2.semilogx(meas_f, model_at_chirp.real, "r--", lw=0.8, label="model: Re Z of the fundamental, smith")
    ax2.axhline(0, color="0.5", lw=0.8)
    ax1.set_xlabel("frequency (Hz)")
    ax1.set_ylabel("|Z| (Nm s/rad)")
    ax2.set_xlabel("frequency (Hz)")
    ax2.set_ylabel("effective damping (Nm s/rad)")
    ax2.set_ylim(-2, 3)
    ax1.legend(fontsize=6)
    ax2.legend(fontsize=6)
    fig.tight_layout()
    save(fig, path)


def _fig_zwidth(zw, path):
    fig = new_figure((4.5, 3.6))
    ax = fig.add_subplot(1, 1, 1)
    for name, pts in zw.items():
        b = [p.damping_nms_per_rad for p in pts if p.max_stiffness_nm_per_rad is not None]
        k = [p.max_stiffness_nm_per_rad for p in pts if p.max_stiffness_nm_per_rad is not None]
        ax.plot(b, k, "o-", label=name)
    ax.legend(fontsize=7)
    _finish(fig, ax, "virtual damping B (Nm s/rad)", "largest passive K (Nm/rad)", path)


def _fig_check(check, path):
    fig = new_figure((4.5, 3.6))
    ax = fig.add_subplot(1, 1, 1)
    for p in check.points:
        ax.plot(
            p.stiffness_nm_per_rad,
            p.damping_nms_per_rad,
            marker="o" if p.predicted_stable else "x",
            color="tab:green" if p.twin_stable else "tab:red",
            ms=7,
            mfc="none",
        )
    for o in check.onsets:
        if math.isfinite(o.model_nm_per_rad):
            ax.plot(o.model_nm_per_rad, o.damping_nms_per_rad, "k|", ms=12)
        if math.isfinite(o.twin_nm_per_rad):
            ax.plot(o.twin_nm_per_rad, o.damping_nms_per_rad, "m|", ms=12)
    ax.set_title("o/x: model stable/unstable; green/red: twin; | onsets (black model, magenta twin)", fontsize=6)
    _finish(fig, ax, "arm stiffness (Nm/rad)", "arm damping (Nm s/rad)", path)


def _finish(fig, ax, xlabel: str, ylabel: str, path) -> None:
    """Label a one-axes figure's axes, lay it out and save it."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    fig.tight_layout()
    save(fig, path)


def compute(model, bench_for, quick: bool = False) -> dict:
    """Every number of the section, for the design ``model`` (a sampled-convention plant):
    ``bench_for(name, noise=True)`` gives the twin's bench of each experiment."""
    bench = bench_for("hri-chirp")
    params = bench.params
    ctls = designs(model)
    f = interaction.port_grid_hz(SAMPLE_PERIOD_S, n=300)
    # the friction's viscous part alone: the safe verdict's (the least damping), and the chirp's
    # (above ~5 Hz its 0.3 rad/s move the link less than the Dahl break-away: pre-sliding, little
    # dissipation)
    out = output_side(params)
    res = {"designs": {}, "envelopes": {}}
    for name, ctl in ctls.items():
        jm = interaction.JointModel(model, out)
        port = jm.port(ctl)
        pas = interaction.passivity(port, freq_hz=f)
        env_res = {}
        for ename, e in human.ENVELOPES.items():
            env = interaction.ArmEnvelope(ename, **e)
            env_res[ename] = interaction.stable_region(jm, ctl, env, 20 if quick else 40, 20 if quick else 40)
        added = 1.25 * max(0.0, -pas.min_real_part)
        zw = interaction.zwidth(port.with_damping(added), interaction.ZWIDTH_DAMPINGS)
        res["designs"][name] = {"passivity": pas, "region": env_res, "zwidth": zw, "added": added, "port": port}
    res["open_loop"] = interaction.passivity(interaction.JointModel(model, out).port(None), freq_hz=f)
    log = hri_chirp(bench, ctls["smith"], duration_s=10.0 if quick else 20.0)
    frf = interaction.port_frf(log["theta_o_enc"], log["T_o"], 1.0 / bench.dt)
    quality, reasons = interaction.grade_port_frf(frf)
    m = (frf.freq_hz >= 2.0) & (frf.freq_hz <= 150.0) & (frf.coherence >= 0.9)
    zm = interaction.JointModel(model, out).port(ctls["smith"]).impedance(frf.freq_hz[m])
    rel = np.abs(zm - frf.response[m]) / np.maximum(np.abs(frf.response[m]), np.abs(zm))
    band = (frf.freq_hz[m] > 8.0) & (frf.freq_hz[m] < 25.0)
    res["chirp"] = {
        "twin_min_re": float(frf.response[m][band].real.min()),
        "model_min_re": float(zm[band].real.min()),
        "frf": frf,
        "mask": m,
        "model": zm,
        "median_rel": float(np.median(rel)),
        "quality": quality,
        "reasons": reasons,
    }
    res["check"] = {
        name: check_arms(bench_for("hri-check", noise=False), ctl, model, CHECK_STIFFNESS, CHECK_DAMPING, CHECK_INERTIA)
        for name, ctl in ctls.items()
    }
    res["f"] = f
    return res


def _region_sentence(region) -> str:
    bad = [p for p in region if not p.stable]
    if not bad:
        return f"stable at all {len(region)} points"
    kmin = min(p.stiffness_nm_per_rad for p in bad)
    bmax = max(p.damping_nms_per_rad for p in bad)
    return f"unstable at {len(bad)} of {len(region)} points (stiffness from {kmin:.3g} Nm/rad, damping up to {bmax:.3g} Nm s/rad)"


def section(ctx):
    """The "Beyond the paper: coupled stability" section (hook of
    :data:`rdht.paper.reproduce.BEYOND_THE_PAPER`)."""
    from rdht.paper.section import Section

    quick = bool(getattr(ctx.cfg, "quick", False))
    res = compute(ctx.results.design_plant, lambda name, noise=True: ctx.cfg.bench(name, noise=noise), quick=quick)
    return build_section(res, ctx.out_dir, Section)


def build_section(res, out_dir, section_type):
    """The section from :func:`compute`'s numbers: its figures written into ``out_dir``, its
    notes and metrics in a ``section_type`` (the report's Section)."""
    _figures(res, out_dir)
    check_notes, metrics = _check_notes(res)
    notes = [*_port_notes(res), *_region_notes(res), *_zwidth_notes(res), *check_notes]
    metrics.update(
        {n: {**metrics.get(n, {}), "min_real_part": d["passivity"].min_real_part} for n, d in res["designs"].items()}
    )
    metrics["port_median_rel"] = res["chirp"]["median_rel"]
    return section_type(key="hri", title="Beyond the paper: coupled stability", notes=tuple(notes), metrics=metrics)


def _figures(res, out_dir) -> None:
    """The section's four figures."""
    f = res["f"]
    models = {n: (d["port"].impedance(f), d["passivity"].effective_damping) for n, d in res["designs"].items()}
    ch = res["chirp"]
    _fig_port(
        f,
        models,
        ch["frf"].freq_hz[ch["mask"]],
        ch["frf"].response[ch["mask"]],
        os.path.join(out_dir, "beyond_hri_port.png"),
        ch["model"],
    )
    env_fig = region_figure(res["designs"]["smith"]["region"]["elbow"], "elbow, smith")
    save(env_fig, os.path.join(out_dir, "beyond_hri_region.png"))
    _fig_zwidth({n: d["zwidth"] for n, d in res["designs"].items()}, os.path.join(out_dir, "beyond_hri_zwidth.png"))
    _fig_check(res["check"]["smith"], os.path.join(out_dir, "beyond_hri_check.png"))


def _port_notes(res) -> list:
    """The port's model and measurement, and the passivity table."""
    ch = res["chirp"]
    notes = [
        "The torque-controlled joint as a person holding the link feels it: the driving-point impedance "
        "Z = torque / output velocity with the controller holding 0 Nm, from the model (the designed sampled "
        "loop with its exact fractional delay, the SOPDT design plant, the twin's parts: the motor side as one "
        "inertia, rotor, pulley and the lines' fluid, on its viscous friction and the lines' flow resistance; the "
        "transmission's stiffness and loss from the plant's pole; the link inertia; friction as its viscous part) "
        "and measured on the twin by `rdht bench hri-chirp`. A sampled port is passive when the "
        "Hermitian part of its harmonic transfer function is positive semi-definite; its effective damping "
        "(half the smallest eigenvalue) is Re Z for a continuous port.",
        "![Port impedance and effective damping of the torque-controlled joint](beyond_hri_port.png)",
        f"*Figure: Port impedance and effective damping of the torque-controlled joint. Left |Z|, right "
        f"the effective damping; solid: the model's sampled port for smith, "
        f"filtered_smith and the paper's printed gains, friction as its viscous part (the least damping; the "
        f"effective damping includes the aliases); dots: the twin's port chirp with smith, its Re Z; dashed: "
        f"the model's fundamental Z, the curve the dots are compared with (lowest real part in 8-25 Hz: twin "
        f"{ch['twin_min_re']:.3g}, model {ch['model_min_re']:.3g} Nm s/rad). "
        f"Median relative difference model/twin over the coherent 2-150 Hz band: {ch['median_rel']:.1%} "
        f"(port FRF graded {ch['quality']}; the model lumps the distributed line).*",
    ]
    rows = [
        "| design | passive | min effective damping (Nm s/rad) | at (Hz) | non-passive bands (Hz) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for n, d in [*res["designs"].items(), ("open loop", {"passivity": res["open_loop"]})]:
        p = d["passivity"]
        bands = ", ".join(f"{lo:.3g}-{hi:.3g}" for lo, hi in p.non_passive_band_hz) or "none"
        rows.append(
            f"| {n} | {'yes' if p.passive else 'no'} | {p.min_real_part:.3g} | {p.freq_hz_at_min:.3g} | {bands} |"
        )
    notes.append("\n".join(rows))
    return notes


def _region_notes(res) -> list:
    """The stable region over the human envelopes."""
    rows = ["| design | elbow envelope | wrist envelope |", "| --- | --- | --- |"]
    for n, d in res["designs"].items():
        rows.append(f"| {n} | {_region_sentence(d['region']['elbow'])} | {_region_sentence(d['region']['wrist'])} |")
    return [
        "**Coupled stability over the human envelopes** (arm as inertia-damper-spring at the joint, "
        "behind the load cell and handle; ranges and sources in docs/hri.md; each envelope at its "
        "lowest and highest inertia):",
        "\n".join(rows),
        "![Coupled-stability map of the paper's design over the elbow envelope](beyond_hri_region.png)",
        "*Figure: Coupled-stability map of the paper's design over the elbow envelope. Stable (green) and "
        "unstable (red) arms, smith, at the envelope's two inertias: "
        "the stiff, lightly damped corner is where the loop's negative effective damping meets the arm's resonance.*",
    ]


def _zwidth_notes(res) -> list:
    """The Z-width with the missing damping added."""
    zrows = [
        "| virtual damping B (Nm s/rad) | " + " | ".join(res["designs"]) + " |",
        "| --- |" + " --- |" * len(res["designs"]),
    ]
    for i, b in enumerate(interaction.ZWIDTH_DAMPINGS):
        cells = []
        for d in res["designs"].values():
            k = d["zwidth"][i].max_stiffness_nm_per_rad
            cells.append("none" if k is None else f"{k:.4g}")
        zrows.append(f"| {b:g} | " + " | ".join(cells) + " |")
    added = ", ".join(f"{n} {d['added']:.3g}" for n, d in res["designs"].items())
    return [
        f"**Z-width.** No design's port is passive on its own, so no virtual spring-damper on top renders "
        f"passively; with 1.25 x the physical damping each lacks added at the output ({added} Nm s/rad), the "
        f"largest passive virtual stiffness per virtual damping (Nm/rad):",
        "\n".join(zrows),
        "![Z-width of the designs with the missing damping added](beyond_hri_zwidth.png)",
        "*Figure: Z-width of the designs with the missing damping added: the largest virtual stiffness that stays "
        "passive for each virtual damping, each design, with the physical damping each lacks added at the output.*",
    ]


def _check_notes(res) -> tuple[list, dict]:
    """The twin's check of the coupled verdict: its table and prose, and its metrics."""
    crow = [
        "| design | points | verdicts agree (outside +/-10 % of the onset) | onsets: model / twin (Nm/rad) at B (Nm s/rad) | within 10 % |",
        "| --- | --- | --- | --- | --- |",
    ]
    metrics, diffs = {}, []
    for n, c in res["check"].items():
        far = [p for p in c.points if not c.near_onset(p)]
        agree = sum(p.predicted_stable == p.twin_stable for p in far)
        ons = [o for o in c.onsets if math.isfinite(o.model_nm_per_rad) and math.isfinite(o.twin_nm_per_rad)]
        on_txt = "; ".join(
            f"{o.model_nm_per_rad:.3g} / {o.twin_nm_per_rad:.3g} at {o.damping_nms_per_rad:g}" for o in ons
        )
        within = all(o.relative_difference <= ONSET_RTOL for o in ons)
        crow.append(f"| {n} | {len(c.points)} | {agree} of {len(far)} | {on_txt} | {'yes' if within else '**no**'} |")
        metrics[n] = {
            "points": len(c.points),
            "agree": agree,
            "far": len(far),
            "onsets": [(o.damping_nms_per_rad, o.model_nm_per_rad, o.twin_nm_per_rad) for o in ons],
        }
        diffs += [(o.twin_nm_per_rad - o.model_nm_per_rad) / o.model_nm_per_rad for o in ons]
    if diffs and max(abs(x) for x in diffs) > ONSET_RTOL:
        crow.append(
            f"\nThe twin's onsets lie {min(diffs):+.1%} to {max(diffs):+.1%} from the model's (positive: the twin turns "
            f"unstable at a higher arm stiffness, the model on the safe side), more than the 10 % asked somewhere. "
            f"The model is within about 1 % of the twin linearised with its friction's describing function "
            f"(python studies/hri_model.py); what is left is the twin's friction itself beside its describing "
            f"function at the runs' mean amplitudes."
        )
    notes = [
        f"**The twin's check** (elbow, J = {CHECK_INERTIA:g} kg m^2): each arm on the twin's handle, the loop "
        f"kicked by an 8 Nm, 50 ms setpoint pulse, the growth rate of the output's envelope against the model's "
        f"largest pole; the model's friction is its Dahl model's describing function (a spring and a damper) at "
        f"the runs' angle and velocity amplitudes.",
        "\n".join(crow),
        "![Twin check points](beyond_hri_check.png)",
        "*Figure: Twin check points. Marker o/x the model's stable/unstable verdict, colour the twin's (green stable, red "
        "unstable); ticks: onset stiffness per damping, black model, magenta twin.*",
    ]
    return notes, metrics
