"""``rdht tune``'s report as a library call: the design of equation (7) for a plant and a target,
every structure side by side with its robustness, the certificate of a measured FRF when there is
one, the warnings, and whether the design may be saved.

>>> from rdht import workflow                                                  # doctest: +SKIP
>>> rep = workflow.tune_report(plant, 25.0, 0.7071, 1e-3)                       # doctest: +SKIP
>>> print(rep.to_text())                                                        # doctest: +SKIP
>>> rep.controller.save("ctl.json") if rep.refusal is None else rep.refusal     # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from rdht._validate import InputError
from rdht.workflow.certify import (
    Certification,
    certify_design,
    default_structure_options,
    options_text,
    save_refusal,
    structure_max_target,
)

__all__ = ["EQUATIONS", "TuneReport", "certificate_summary", "loop_robustness", "tune_report"]

#: the difference equations of the discrete controller, as the report prints them
EQUATIONS = (
    "u[k] = c0 e[k] + i[k] + f[k],  i[k+1] = i[k] + r_i e[k],  f[k+1] = a f[k] + r_f e[k]   (e: predictor error, Nm)"
)


@dataclass(frozen=True)
class TuneReport:
    """What ``rdht tune`` reports for one plant and target (:func:`tune_report`).

    Attributes
    ----------
    plant : rdht.model.plant.PlantModel
        The sampled design model.
    target_freq_hz, target_zeta, dt_s : float
        The target, Hz and damping, and the sample period, s.
    structure_requested : str
        The structure asked for ("auto" included).
    convention, delay_given_s
        The delay convention the plant was given in and its delay as given, s (named in the text).
    controller : rdht.control.controller.TorqueController
        The design (design only: its compiled kernel is not loaded).
    structures : tuple of rdht.control.structures.StructureSummary
        Every structure with a design for this plant, the chosen per-plant one last when it
        has options of its own.
    chosen : rdht.control.structures.StructureSummary
        The chosen structure's summary (its robustness is the report's).
    labels : dict
        ``id(summary) -> label`` of each row (the per-plant one names its options).
    unavailable : dict
        Structure -> why this plant has no design of it.
    certificate : rdht.control.robust.Certificate or None
        The measured FRF's certificate.
    robust : dict or None
        Its summary for the chosen structure (``tune --json``'s ``robust``).
    warnings : tuple of str
        Soft problems, one sentence each, without the save refusal.
    refusal : str or None
        Why the design must not be saved without an override (:func:`save_refusal`).
    notes : tuple of str
        Why a plant file gave no certificate, when it gave none.
    """

    plant: object
    target_freq_hz: float
    target_zeta: float
    dt_s: float
    structure_requested: str
    convention: str
    delay_given_s: float
    controller: object
    structures: tuple
    chosen: object
    labels: dict
    unavailable: dict
    certificate: object | None
    robust: dict | None
    warnings: tuple
    refusal: str | None
    notes: tuple = field(default_factory=tuple)

    def messages(self, saved: bool = False) -> list[str]:
        """The warnings to show, the save refusal last (saying it was saved when ``saved``)."""
        out = list(self.warnings)
        if self.refusal is not None:
            out.append(self.refusal + ("; saved because of --force" if saved else ""))
        return out

    def to_dict(self, saved: str | None = None) -> dict:
        """The report as ``rdht tune --json`` prints it; ``saved``: the ctl.json written, if any."""
        from rdht.control.analysis import delay_free_margins
        from rdht.control.tuning import target_model, tune

        plant, ctl = self.plant, self.controller
        kb = tune(plant, self.target_freq_hz, self.target_zeta)
        par = kb.to_parallel()
        dpid = ctl.pid
        margins = delay_free_margins(kb, plant)
        target = target_model(plant, self.target_freq_hz, self.target_zeta)
        dp = plant.discretize(self.dt_s)
        dm = self.delay_margins()
        r = self.chosen.robustness
        out = {
            "plant": {
                "freq_hz": plant.freq_hz,
                "zeta": plant.zeta,
                "gain": plant.gain,
                "delay_ms_sampled": plant.delay_s * 1e3,
                "delay_ms_continuous": (plant.delay_s + 0.5 * self.dt_s) * 1e3,
                "delay_convention_given": self.convention,
            },
            "target": {"freq_hz": target.freq_hz, "zeta": target.zeta},
            "kb_p": kb.kb_p,  # the kb-form gains (6) by the names ctl.json and KbPid use
            "kb_i": kb.kb_i,
            "kb_d": kb.kb_d,
            "tf_s": kb.tf_s,
            "kp_bar": kb.kb_p,  # aliases of kb_p, kb_i, kb_d, tf_s: kept for one release
            "ki_bar": kb.kb_i,
            "kd_bar": kb.kb_d,
            "Tf": kb.tf_s,
            "kp": par.kp,
            "ki": par.ki,
            "kd": par.kd,
            "phase_margin_deg": margins.phase_margin_deg,
            "crossover_hz": margins.crossover_hz,
            "discrete": {
                "dt_s": self.dt_s,
                "c0": dpid.c0,
                "r_i": dpid.r_i,
                "r_f": dpid.r_f,
                "a": dpid.a,
                "equations": EQUATIONS,
                "ki_equivalent": dpid.integral_gain,
                "tf_equivalent_s": dpid.filter_time_constant_s,
                "delay_samples_sampled": dp.delay_samples + dp.delay_fraction,
            },
            "robustness": {
                "delay_margin_plus_ms": dm.plus_s * 1e3,
                "delay_margin_minus_ms": dm.minus_s * 1e3,
                "delay_margin_searched_ms": dm.search_s * 1e3,
                "stable_with_freq_error": {"-10%": r.stable_freq_minus_10, "+10%": r.stable_freq_plus_10},
            },
            "saved": saved,
            "structure": ctl.structure,
            "structure_requested": self.structure_requested,
            "structure_options": ctl.structure_options,
            "structure_choice": ctl.structure_choice,
        }
        chosen_dict = self.chosen.to_dict()
        out["filter"], out["filter_2"] = chosen_dict["filter"], chosen_dict["filter_2"]
        out["structures"] = [self._row_dict(x) for x in self.structures] + [
            {"structure": name, "unavailable": why} for name, why in self.unavailable.items()
        ]
        out["robust"] = self.robust
        out["refused_without_force"] = self.refusal
        return out

    def delay_margins(self):
        """The chosen loop's delay margins from the model's delay
        (:class:`rdht.control.analysis.DelayMargins`), searched to the report's reach."""
        from rdht.control.analysis import DelayMargins, default_delay_search_s

        r, tau = self.chosen.robustness, self.plant.delay_s
        search_s = default_delay_search_s(self.plant, self.target_freq_hz)
        return DelayMargins(plus_s=r.delay_max_s - tau, minus_s=r.delay_min_s - tau, search_s=search_s)

    def _row_dict(self, x) -> dict:
        """One structure's row of ``tune --json``: its summary, and its certified targets when a
        measured FRF certifies (the registered structures' default options)."""
        d = x.to_dict()
        label = self.labels[id(x)]
        if label != x.structure:
            d["label"] = label
        cert = self.certificate
        if cert is not None and label == x.structure and x.structure in [c.structure for c in cert.designs]:
            d["certified_target_freq_hz"] = [[a, b] for a, b in cert.design(x.structure).max_target.intervals]
        return d

    def to_text(self, saved: str | None = None) -> str:
        """The report as ``rdht tune`` prints it (the lines, without a final newline)."""
        from rdht.control.analysis import delay_free_margins
        from rdht.control.tuning import target_model, tune

        plant, ctl = self.plant, self.controller
        kb = tune(plant, self.target_freq_hz, self.target_zeta)
        par = kb.to_parallel()
        margins = delay_free_margins(kb, plant)
        target = target_model(plant, self.target_freq_hz, self.target_zeta)
        tau_ms = plant.delay_s * 1e3
        tau_c_ms = (plant.delay_s + 0.5 * self.dt_s) * 1e3
        lines = [
            f"plant (2): w = {plant.freq_hz:g} Hz, zeta = {plant.zeta:g}, tau = {tau_ms:g} ms sampled "
            f"({tau_c_ms:g} ms continuous; given {self.delay_given_s * 1e3:g} ms {self.convention})",
            f"target (8): w_t = {target.freq_hz:g} Hz, xi_t = {target.zeta:.4g}",
            "",
            "kb-form (6), tuned by (7)       parallel form (5)",
            f"  kb_p = {kb.kb_p:<12.6g} Nm/Nm    kp = {par.kp:<12.6g} Nm/Nm",
            f"  kb_i = {kb.kb_i:<12.6g} 1/s      ki = {par.ki:<12.6g} 1/s",
            f"  kb_d = {kb.kb_d:<12.6g} s        kd = {par.kd:<12.6g} s",
            f"  Tf   = {kb.tf_s:<12.6g} s        Tf = {par.tf_s:<12.6g} s",
            "",
            f"delay-free loop C*P_p0: phase margin {margins.phase_margin_deg:.1f} deg at {margins.crossover_hz:.2f} Hz",
        ]
        if ctl.structure_choice is not None:
            lines.append(f"structure auto: {ctl.structure_choice['reason']}")
        dm = self.delay_margins()
        r = self.chosen.robustness
        hi_mark = "+" if dm.plus_s >= dm.search_s - 1e-9 else ""  # "+": no edge found within the search
        lines.append(
            f"{self.labels[id(self.chosen)]} loop stable for a true plant delay from {tau_ms + dm.minus_s * 1e3:.2f} to "
            f"{tau_ms + dm.plus_s * 1e3:.2f}{hi_mark} ms sampled (model {tau_ms:g} ms); with w off by -10 %: "
            f"{_stable(r.stable_freq_minus_10)}, +10 %: {_stable(r.stable_freq_plus_10)}"
        )
        lines.append("")
        lines += self._side_by_side_lines()
        if self.robust is not None:
            m = self.robust["max_target_freq_hz"]
            sets = self.robust.get("certified_target_freq_hz") or []
            lines.append(
                f"robust maximum target for {ctl.structure} (certified from {self.robust['source']}): "
                f"{'none' if m is None else format(m, '.2f') + ' Hz'}; certified targets: "
                + (", ".join(f"{a:.2f}-{b:.2f} Hz" for a, b in sets) if sets else "none")
            )
        lines.append("")
        lines += self._discrete_lines()
        if saved is not None:
            lines += ["", f"saved {saved}"]
        return "\n".join(lines)

    def _side_by_side_lines(self) -> list[str]:
        """The structures' table and, for a structure with F, its filter sections."""
        width = max([16] + [len(v) for v in self.labels.values()])
        lines = [
            "structures side by side (same PID; robustness of the sampled loop, 1 Nm input-disturbance step on "
            "the model):",
            f"    {'structure':<{width}s} {'true delay survived':<22s} {'w -10 %':<9s} {'w +10 %':<9s} {'peak':<10s} "
            "2 % settling",
        ]
        for x in self.structures:
            r = x.robustness
            mark = "*" if x is self.chosen else " "
            top = "+" if r.delay_max_searched else ""
            delays = f"{r.delay_min_s * 1e3:.2f} - {r.delay_max_s * 1e3:.2f}{top} ms"
            peak = f"{x.disturbance_peak:.2f} Nm"
            w_lo, w_hi = _stable(r.stable_freq_minus_10), _stable(r.stable_freq_plus_10)
            settling = (
                f"{x.disturbance_settling_s * 1e3:.0f} ms" if math.isfinite(x.disturbance_settling_s) else "not settled"
            )
            lines.append(
                f"  {mark} {self.labels[id(x)]:<{width}s} {delays:<22s} {w_lo:<9s} {w_hi:<9s} {peak:<10s} {settling}"
            )
        for name, why in self.unavailable.items():
            lines.append(f"    {name:<{width}s} no design for this plant: {why}")
        if any(x.robustness.delay_max_searched for x in self.structures):
            lines.append(
                f"    (+: stable up to the end of the search, {self.structures[0].robustness.search_s * 1e3:.2f} ms)"
            )
        if self.controller.structure != "smith":
            lines.append("  model-error filter, e = r - (y0 + F(z) (y - yd)), F(z) = F1(z) F2(z):")
            for label, f in (("F1", self.chosen.filter.first), ("F2", self.chosen.filter.second)):
                lines.append(f"    {label}(z) = ({_poly(f.b0, f.b1, f.b2)}) / ({_poly(1.0, f.a1, f.a2)})")
        return lines

    def _discrete_lines(self) -> list[str]:
        """The discrete controller's coefficients, with what each one is."""
        dpid = self.controller.pid
        dp = self.plant.discretize(self.dt_s)
        return [
            f"discrete controller at dt = {self.dt_s * 1e3:g} ms (exact ZOH design, predictor delay "
            f"{dp.delay_samples + dp.delay_fraction:g} samples):",
            f"  {EQUATIONS}",
            f"  c0  = {dpid.c0:<12.6g} direct (proportional) gain, Nm/Nm",
            f"  r_i = {dpid.r_i:<12.6g} integrator gain per sample (= k_i dt, k_i = {dpid.integral_gain:.6g} 1/s)",
            f"  r_f = {dpid.r_f:<12.6g} gain of the filtered part",
            f"  a   = {dpid.a:<12.6g} pole of the filtered part (T_f = {dpid.filter_time_constant_s:.6g} s)",
        ]


def _stable(ok: bool) -> str:
    return "stable" if ok else "UNSTABLE"


def _poly(c0: float, c1: float, c2: float) -> str:
    """c0 + c1 z^-1 + c2 z^-2 with its signs (no '+ -')."""
    out = f"{c0:.6g}"
    for c, power in ((c1, " z^-1"), (c2, " z^-2")):
        out += f" {'-' if c < 0 else '+'} {abs(c):.6g}{power}"
    return out


def certificate_summary(
    certification: Certification,
    structure: str,
    target_freq_hz: float,
    target_zeta: float,
    dt_s: float,
    options: dict | None = None,
) -> tuple[dict | None, str | None]:
    """(summary, warning or None) of a certification for one structure: ``tune --json``'s
    ``robust`` (its source, maximum target, index at the target and certified targets) and the
    sentence when the target is not certified.

    Parameters
    ----------
    certification : Certification
        From :func:`certify_design`; None summary when it holds no certificate.
    structure : str
        A registered structure.
    target_freq_hz, target_zeta : float
        The design's target, Hz and damping.
    dt_s : float
        The design's sample period, s.
    options : dict, optional
        The structure's options when they are not its defaults (structure "auto"'s per-plant
        F): its index and certified targets are then computed on the same model error.
    """
    cert, src = certification.certificate, certification.source
    if cert is None:
        return None, None
    options = dict(options or {})
    per_plant = options not in ({}, default_structure_options(structure))
    d = cert.design(structure)
    if per_plant:
        from rdht.control import robust  # only when a measured FRF certifies

        mt = structure_max_target(cert, structure, options, target_zeta, dt_s)
        at = robust.robust_index(
            cert.error,
            cert.model,
            target_freq_hz,
            target_zeta,
            dt_s,
            structure,
            cert.beyond_band_error,
            tuple(sorted(options.items())),
        )
    else:
        mt, at = d.max_target, d.at_target
    m = mt.max_target_freq_hz
    out = {
        "source": src,
        "structure": structure,
        "max_target_freq_hz": m if math.isfinite(m) else None,
        "safety": cert.safety,
        "index": None if at is None else at.index,
        "tightest_freq_hz": None if at is None else at.tightest_freq_hz,
        "certified_target_freq_hz": [[a, b] for a, b in mt.intervals],
    }
    if per_plant:
        out["structure_options"] = options
    warn = None
    if per_plant:
        if not mt.certifies(target_freq_hz):
            warn = (
                f"the target {target_freq_hz:g} Hz is outside the targets {src} certifies for "
                f"{structure} ({options_text(options)}) (safety {cert.safety:g})"
            )
    elif not math.isfinite(m) or target_freq_hz > m:
        warn = (
            f"the target {target_freq_hz:g} Hz exceeds the robust maximum "
            f"{'(none certified)' if not math.isfinite(m) else format(m, '.2f') + ' Hz'} that {src} certifies "
            f"for structure {structure!r} (safety {cert.safety:g}; see 'rdht robust')"
        )
    return out, warn


def tune_report(
    plant,
    target_freq_hz: float,
    target_zeta: float,
    dt_s: float,
    *,
    structure: str = "smith",
    convention: str = "sampled",
    delay_given_s: float | None = None,
    plant_file=None,
    plant_path=None,
    frf_path=None,
    frf_input: str = "T_d",
    frf_output: str = "T_p",
    allow_poor_fit: bool = False,
) -> TuneReport:
    """Design the controller for a plant and a target and report it as ``rdht tune`` does.

    The certificate of a measured FRF first (``frf_path``, or the FRF ``plant_file`` stores:
    :func:`certify_design`), because structure "auto" compares its candidates on it; then the
    design (:meth:`TorqueController.design`, design only), every registered structure side by
    side on the model with true delays searched to the real edge
    (:func:`rdht.control.analysis.default_delay_search_s`), the warnings and the save refusal
    (:func:`save_refusal`).

    Parameters
    ----------
    plant : rdht.model.plant.PlantModel
        The design model in the sampled convention at ``dt_s``.
    target_freq_hz, target_zeta : float
        The closed-loop target, Hz and damping.
    dt_s : float
        The sample period, s.
    structure : str
        A registered structure or "auto".
    convention : str
        The delay convention the plant was given in ("continuous" or "sampled"), and
    delay_given_s : float, optional
        its delay as given, s (default: the model's): both named in the text.
    plant_file : rdht.model.plantfile.PlantFile, optional
        The plant file ``plant`` comes from, whose stored FRF certifies the design.
    plant_path : str, optional
        Where it was read from.
    frf_path, frf_input, frf_output, allow_poor_fit
        A measured log or FRF file to certify from instead, its columns, and whether a poor fit
        may certify (:class:`PoorFitError` otherwise).

    Returns
    -------
    TuneReport
    """
    from rdht.control.controller import TorqueController, check_sampling, check_target

    # bound every input before anything sized by them is built (the certificate's scans)
    check_sampling(dt_s, plant.delay_s)
    check_target(plant, target_freq_hz, target_zeta, dt_s)
    c = certify_design(
        target_freq_hz,
        target_zeta,
        dt_s,
        plant=plant_file if frf_path is None else None,
        plant_path=plant_path,
        frf_path=frf_path,
        frf_input=frf_input,
        frf_output=frf_output,
        allow_poor_fit=allow_poor_fit,
    )
    notes = () if c.skipped is None else (f"{plant_path}: the robustness certification was skipped: {c.skipped}",)
    first = "smith" if structure == "auto" else structure
    robust_out, robust_warn = certificate_summary(c, first, target_freq_hz, target_zeta, dt_s)
    ctl = TorqueController.design(
        plant, target_freq_hz, target_zeta, dt=dt_s, structure=structure, certificate=c.certificate, design_only=True
    )
    options = ctl.structure_options
    if structure == "auto" and robust_out is not None and ctl.structure != "smith":
        robust_out, robust_warn = certificate_summary(c, ctl.structure, target_freq_hz, target_zeta, dt_s, options)
    side, unavailable, chosen, labels = _side_by_side(plant, ctl, target_freq_hz)
    warnings = _warnings(plant, target_freq_hz, structure, side, chosen, c.certificate) + (
        [robust_warn] if robust_warn else []
    )
    return TuneReport(
        plant=plant,
        target_freq_hz=target_freq_hz,
        target_zeta=target_zeta,
        dt_s=dt_s,
        structure_requested=structure,
        convention=convention,
        delay_given_s=plant.delay_s if delay_given_s is None else delay_given_s,
        controller=ctl,
        structures=tuple(side),
        chosen=chosen,
        labels=labels,
        unavailable=unavailable,
        certificate=c.certificate,
        robust=robust_out,
        warnings=tuple(warnings),
        refusal=_refusal(ctl, plant, chosen, robust_out, target_freq_hz, target_zeta),
        notes=notes,
    )


def _warnings(plant, target_freq_hz: float, structure: str, side, chosen, cert) -> list[str]:
    """The design's soft problems: a target at or above the plant's frequency, filtered_smith
    asked by name and less robust than smith."""
    out = []
    if target_freq_hz >= plant.freq_hz:
        out.append(
            f"the target frequency {target_freq_hz:g} Hz is at or above the plant's natural "
            f"frequency {plant.freq_hz:g} Hz: the design cancels the plant poles and asks the motor "
            f"to drive the transmission faster than its resonance (large, noise-sensitive gains)"
        )
    if structure == "filtered_smith":
        smith_row = next(x for x in side if x.structure == "smith")
        weaker = _less_robust(chosen, smith_row, cert)
        if weaker:
            out.append(
                f"filtered_smith is less robust than smith for this plant and target ({weaker}); "
                "--structure auto keeps the more robust one"
            )
    return out


def loop_robustness(controller, plant, target_freq_hz: float):
    """The true delays the loop of ``controller`` survives on ``plant`` and its stability with
    the plant frequency 10 % off either way, searched as ``rdht tune`` reports its chosen
    structure (to :func:`rdht.control.analysis.default_delay_search_s` for the target).

    Parameters
    ----------
    controller : rdht.control.controller.TorqueController
        The design (its PID and model-error filter F).
    plant : rdht.model.plant.PlantModel
        The sampled model it was designed on.
    target_freq_hz : float
        The design's target, Hz (it sets how far the delays are searched).

    Returns
    -------
    rdht.control.structures.Robustness
    """
    from rdht.control import structures as S

    return S.robustness(controller.pid, controller.config.error_filter, plant, target_freq_hz=target_freq_hz)


def _side_by_side(plant, ctl, target_freq_hz: float):
    """(summaries, unavailable, chosen, labels): every registered structure designed with
    ``ctl``'s PID on ``plant``, and the chosen per-plant one last when its options are its own."""
    from rdht.control import structures as S
    from rdht.control.controller import TorqueController

    side, unavailable = [], {}
    for name in TorqueController.structures:
        try:
            side.append(S.summarize(plant, ctl.pid, name, target_freq_hz=target_freq_hz))
        except InputError as exc:  # a structure this plant has no design for (not the chosen one:
            unavailable[name] = str(exc)  # the controller was designed with it)
    options = ctl.structure_options
    per_plant = ctl.structure != "smith" and options not in ({}, default_structure_options(ctl.structure))
    if per_plant:
        side.append(
            S.summarize(plant, ctl.pid, ctl.structure, filt=ctl.config.error_filter, target_freq_hz=target_freq_hz)
        )
    chosen = side[-1] if per_plant else next(x for x in side if x.structure == ctl.structure)
    labels = {id(x): x.structure for x in side}
    if per_plant:
        labels[id(chosen)] = f"{ctl.structure} ({options_text(options)})"
    return side, unavailable, chosen, labels


def _less_robust(chosen, smith_row, cert) -> str | None:
    """Why ``chosen`` (filtered_smith asked by name) is less robust than smith, or None."""
    r, s = chosen.robustness, smith_row.robustness
    why = []
    if r.delay_max_s < s.delay_max_s - 1e-5 or r.delay_min_s > s.delay_min_s + 1e-5:
        why.append(
            f"true delays {r.delay_min_s * 1e3:.2f}-{r.delay_max_s * 1e3:.2f} ms against smith's "
            f"{s.delay_min_s * 1e3:.2f}-{s.delay_max_s * 1e3:.2f} ms"
        )
    for label, mine, theirs in (
        ("-10 %", r.stable_freq_minus_10, s.stable_freq_minus_10),
        ("+10 %", r.stable_freq_plus_10, s.stable_freq_plus_10),
    ):
        if theirs and not mine:
            why.append(f"unstable with w off by {label}")
    if cert is not None:
        a = cert.design("filtered_smith").at_target
        b = cert.design("smith").at_target
        if a is not None and b is not None and a.index > b.index:
            why.append(f"index {a.index:.3f} on the measured FRF against smith's {b.index:.3f}")
    return "; ".join(why) or None


def _refusal(ctl, plant, chosen, robust_out, target_freq_hz: float, target_zeta: float) -> str | None:
    """Why the design must not be saved without --force, or None (:func:`save_refusal` on the
    certificate summary of a measured FRF, if any)."""
    sets = source = None
    if robust_out is not None:
        sets, source = robust_out.get("certified_target_freq_hz"), robust_out["source"]
        if sets is None:  # a certificate without intervals: its maximum
            m = robust_out.get("max_target_freq_hz")
            sets = [] if m is None else [[0.0, m]]
    r = chosen.robustness
    return save_refusal(
        ctl,
        plant,
        target_freq_hz,
        target_zeta,
        certified_target_freq_hz=sets,
        certificate_source=source,
        stable_with_freq_error=(r.stable_freq_minus_10, r.stable_freq_plus_10),
    )
