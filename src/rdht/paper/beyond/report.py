"""The "Beyond the paper" section of ``rdht reproduce`` on the predicted maximum target and the
filtered Smith predictor: it runs :mod:`~rdht.paper.beyond.experiments`, draws
:mod:`~rdht.paper.beyond.figures`, tables :mod:`~rdht.paper.beyond.comparisons` with the words
of :mod:`~rdht.paper.beyond.text`, and gathers the numbers for metrics.json."""

from __future__ import annotations

import math

from rdht.paper.beyond import comparisons, figures, text
from rdht.paper.beyond.comparisons import Row
from rdht.paper.beyond.experiments import HF_CUT_HZ, HF_FLOOR_NM, HF_JUMP, STRUCTURES, Runs, run_all
from rdht.paper.report import cell
from rdht.paper.section import BeyondContext, Section

#: the subsections, in order: key, title, figure, caption and the function giving their notes
SUBSECTIONS = (
    (
        "beyond_robust",
        "The fastest safe target, predicted from the chirp",
        figures.ROBUST_PNG,
        "the design model's multiplicative error on the twin's chirp, with its H1 band, "
        "against the bound the small-gain certificate allows at each target w_t",
        text.prediction_notes,
    ),
    (
        "beyond_sweep",
        "The sweep of w_t on the twin against the prediction",
        figures.SWEEP_PNG,
        "high-frequency RMS of the settled command per target w_t on the twin, both structures, "
        "with the predicted maximum safe w_t of each",
        text.sweep_notes,
    ),
    (
        "beyond_disturbance",
        "A disturbance-rejecting filtered Smith predictor",
        figures.DISTURBANCE_PNG,
        "T_p after a 1 Nm torque step at the motor and at the link (noise-free twin, T_sp = 0), "
        "smith against filtered_smith",
        text.disturbance_notes,
    ),
    (
        "beyond_robustness",
        "What the filtered predictor costs",
        figures.POSTURES_PNG,
        "closed-loop |T_p / T_sp| with a hand in postures 1-3, smith against filtered_smith, with the target G_t",
        text.cost_notes,
    ),
)


def section(ctx: BeyondContext) -> Section:
    """The section (a hook of :data:`rdht.paper.reproduce.BEYOND_THE_PAPER`): every run on
    benches of the run's own noise streams, both structures designed from the run's design
    model; figures into ``ctx.out_dir``; the comparisons as tables in the subsections."""
    runs = run_all(ctx.results.design_plant, lambda name, noise=True: ctx.cfg.bench(name, noise=noise))
    figures.write_all(runs, ctx.out_dir)
    rows = comparisons.table(runs)
    subs = tuple(
        Section(
            key=key,
            title=title,
            figures=(fig,),
            captions=(caption,),
            notes=(*tables([r for r in rows if r.section == key]), *notes(runs)),
        )
        for key, title, fig, caption, notes in SUBSECTIONS
    )
    return Section(
        key="beyond",
        title="Predicted maximum target and a disturbance-rejecting predictor",
        notes=(
            "Runs beyond the paper's experiments, on benches with their own noise streams; both structures "
            "(smith, the paper's design, and filtered_smith) are designed from the run's design model.",
        ),
        metrics=dict(metrics(runs), comparisons=[r.as_dict() for r in rows]),
        subsections=subs,
    )


def tables(rows: list[Row]) -> list[str]:
    """Markdown tables of ``rows``: one per run of consecutive rows with the same two columns,
    each headed by what its two values are."""
    groups: list = []
    for r in rows:
        if groups and groups[-1][0] == r.columns:
            groups[-1][1].append(r)
        else:
            groups.append((r.columns, [r]))
    out = []
    for (a, b), group in groups:
        lines = [
            f"| quantity | {cell(a)} | {cell(b)} | requirement | verdict |",
            "| --- | --- | --- | --- | --- |",
        ]
        lines += [
            f"| {cell(r.quantity)} | {_value(r.paper)} | {_value(r.reproduced)} | {cell(r.tolerance)} | "
            f"{'met' if r.passed else '**not met**'} |"
            for r in group
        ]
        out.append("\n".join(lines))
    return out


def _value(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.4g}"
    return str(v)


def metrics(runs: Runs) -> dict:
    """The numbers of ``runs`` for ``metrics.json["beyond"]["beyond"]`` (without the comparisons)."""
    model = runs.model
    return {
        "model": {"freq_hz": model.freq_hz, "zeta": model.zeta, "delay_ms_sampled": model.delay_s * 1e3},
        "certificate": runs.certificate.to_dict(),
        "certificate_chirp_to_200_hz": runs.certificate_wide.to_dict(),
        "twin_sweep": {
            st: {
                "freqs_hz": s.freqs_hz.tolist(),
                "hf_rms_nm": s.hf_rms_nm.tolist(),
                "onset_hz": s.onset_hz,
                "last_stable_hz": s.last_stable_hz,
                "rule": f"RMS above {HF_CUT_HZ:g} Hz > {HF_FLOOR_NM:g} Nm after a > {HF_JUMP:g}x jump, or saturation",
            }
            for st, s in runs.sweeps.items()
        },
        "disturbance": {
            f"{st}/{where}": {
                k: r[k] for k in ("peak_nm", "settling_s", "ringing_hz", "ringing_zeta", "plant_mode_residual_nm")
            }
            for (st, where), r in runs.disturbance.items()
        },
        "setpoint": {
            st: {k: v for k, v in runs.setpoint[st].items() if k in ("overshoot_percent", "rms_vs_target")}
            for st in STRUCTURES
        },
        "backdrive": {f"{st}/{f:g}Hz": v for (st, f), v in runs.backdrive.items()},
        "postures": {
            f"{st}/{k}": {a: b for a, b in v.items() if not a.startswith("frf")} for (st, k), v in runs.postures.items()
        },
        "robustness": runs.robustness,
    }
