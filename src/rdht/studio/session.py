"""What ``rdht studio`` computes: a plant source (plant.json, log or FRF file) loaded once, and
per request the design, its closed-loop responses, robustness and certificate, as plain
JSON-ready dicts; the page only draws them.

Every number comes from the library: the design from :meth:`TorqueController.design` (what
``rdht tune`` saves), responses from :mod:`rdht.control.analysis` and
:mod:`rdht.control.structures`, the delay range from :func:`rdht.control.structures.summarize`,
the certificate from :mod:`rdht.control.robust`, the twin from :class:`rdht.twin.Bench`. Hz and
ms at this edge (the page's fields), SI inside.
"""

from __future__ import annotations

import dataclasses
import functools
import io
import math
import os
import threading
import zipfile
from dataclasses import dataclass, field

import numpy as np

from rdht._memo import Memo
from rdht._validate import InputError
from rdht.model.plant import PlantModel
from rdht.model.plantfile import PlantFile, load_plant
from rdht.workflow import DEFAULT_FIT_BAND_HZ as FIT_BAND_HZ  # rdht identify's fit band

#: targets scanned for the certified set: the certificate's own search (robust.max_target)
CERT_SEARCH_HZ = (5.0, 150.0)
#: resolution of the certified set's edges, Hz (robust.max_target bisects each edge to it)
CERT_RESOLUTION_HZ = 0.05
#: points of the Bode plots (log-spaced from BODE_LO_HZ to Nyquist)
BODE_POINTS = 240
BODE_LO_HZ = 0.5
#: the twin's hose when the source does not name one (the paper's 150 cm)
TWIN_HOSE_M = 1.5
#: delay ranges, structure "auto"'s designs and Save's verdicts kept (one per design asked for:
#: a slider moved back redraws at once)
_PER_DESIGN_CACHE = 256
#: designs kept as the page draws them (a slider moved back, a page loaded again: drawn at
#: once); fewer than the other per-design caches, each holds a few thousand numbers
_DESIGN_CACHE = 32
#: region points per axis of the interaction map (``rdht hri --grid``'s default)
HRI_GRID = 40
#: interaction maps kept (one per design and arm asked for)
_HRI_CACHE = 16
#: export archives kept (one per design exported; each holds a compiled FMU)
_EXPORT_CACHE = 4


# ---------------------------------------------------------------------------------------------
# the settings the page sends
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Settings:
    """One design request: target (Hz, damping), structure, sample period (s), torque limit (Nm)."""

    target_freq_hz: float
    target_zeta: float
    structure: str = "smith"
    dt_s: float = 1e-3
    torque_limit_nm: float = 19.6


def field_limits(plant_freq_hz: float) -> dict:
    """The page's fields: their range (what is accepted, in the page's units) and the sliders'
    span (a comfortable part of it)."""
    from rdht.control.controller import DT_RANGE_S, MAX_TORQUE_NM, TARGET_ZETA_RANGE
    from rdht.control.structures import STRUCTURES

    return {
        "target_freq_hz": {"min": 0.0, "min_open": True, "max": None, "slider": [1.0, CERT_SEARCH_HZ[1]], "step": 0.1},
        "target_zeta": {"min": TARGET_ZETA_RANGE[0], "max": TARGET_ZETA_RANGE[1], "slider": [0.3, 2.0], "step": 0.01},
        "dt_ms": {"min": DT_RANGE_S[0] * 1e3, "max": DT_RANGE_S[1] * 1e3, "slider": [0.1, 5.0], "step": 0.1},
        "torque_limit_nm": {"min": 0.0, "min_open": True, "max": MAX_TORQUE_NM, "slider": [1.0, 40.0], "step": 0.1},
        # "auto": TorqueController.design chooses (on the measured FRF when there is one)
        "structure": {"choices": [*STRUCTURES, "auto"]},
        "plant_freq_hz": plant_freq_hz,
    }


def _number(d: dict, key: str, errors: dict) -> float | None:
    v = d.get(key)
    if isinstance(v, str):
        try:
            v = float(v)
        except ValueError:
            errors[key] = f"{key} must be a number, got {v!r:.40}"
            return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        errors[key] = f"{key} must be a number, got {v!r:.40}"
        return None
    if not math.isfinite(v):
        errors[key] = f"{key} must be finite, got {v!r}"
        return None
    return float(v)


def parse_settings(d: dict, plant: PlantModel | None = None) -> tuple[Settings | None, dict[str, str]]:
    """Settings from the page's fields, each checked against the range the design accepts.

    Parameters
    ----------
    d : dict
        ``target_freq_hz`` (Hz, > 0, below Nyquist), ``target_zeta`` (in TARGET_ZETA_RANGE),
        ``structure`` (a registered one), ``dt_ms`` (ms, in DT_RANGE_S, the plant's delay
        within the delay line), ``torque_limit_nm`` (Nm, in (0, MAX_TORQUE_NM]); numbers or
        their text.
    plant : PlantModel, optional
        The design model, for the delay-line check of ``dt_ms``.

    Returns
    -------
    (Settings or None, dict)
        The settings (SI), or None and one sentence per refused field, keyed by the field.
    """
    from rdht.control.controller import DT_RANGE_S, MAX_TORQUE_NM, TARGET_ZETA_RANGE, check_sampling
    from rdht.control.structures import STRUCTURES

    if not isinstance(d, dict):
        return None, {"request": "the request must be a JSON object of the fields"}
    errors: dict[str, str] = {}
    f = _number(d, "target_freq_hz", errors)
    z = _number(d, "target_zeta", errors)
    dt_ms = _number(d, "dt_ms", errors)
    limit = _number(d, "torque_limit_nm", errors)
    structure = d.get("structure", "smith")
    if structure != "auto" and structure not in STRUCTURES:
        errors["structure"] = f"structure must be one of {', '.join(STRUCTURES)}, auto, got {structure!r:.40}"
    lo, hi = (x * 1e3 for x in DT_RANGE_S)
    if dt_ms is not None:
        if not lo <= dt_ms <= hi:
            errors["dt_ms"] = f"dt_ms must lie in [{lo:g}, {hi:g}] ms, got {dt_ms:g}"
        elif plant is not None:
            try:
                check_sampling(dt_ms * 1e-3, plant.delay_s)
            except InputError as exc:
                errors["dt_ms"] = str(exc)
    if z is not None and not TARGET_ZETA_RANGE[0] <= z <= TARGET_ZETA_RANGE[1]:
        errors["target_zeta"] = (
            f"target_zeta must lie in [{TARGET_ZETA_RANGE[0]:g}, {TARGET_ZETA_RANGE[1]:g}], got {z:g}"
        )
    if f is not None:
        if not f > 0:
            errors["target_freq_hz"] = f"target_freq_hz must be > 0 Hz, got {f:g}"
        elif dt_ms is not None and "dt_ms" not in errors and not f < 0.5e3 / dt_ms:
            errors["target_freq_hz"] = (
                f"target_freq_hz must be below the Nyquist frequency {0.5e3 / dt_ms:g} Hz of dt = {dt_ms:g} ms, "
                f"got {f:g}"
            )
    if limit is not None and not 0 < limit <= MAX_TORQUE_NM:
        errors["torque_limit_nm"] = f"torque_limit_nm must lie in (0, {MAX_TORQUE_NM:g}] Nm, got {limit:g}"
    if errors:
        return None, errors
    return Settings(f, z, structure, dt_ms * 1e-3, limit), {}


# ---------------------------------------------------------------------------------------------
# the plant source
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Measured:
    """A measured FRF and what the certificate needs of it: the model error (fixed once the
    source is read), the sampled model it is relative to, and the sample period it was
    measured at (None for an FRF file's fit: the design's)."""

    frf: object  # shown on the page: the stored FRF (MeasuredFRF) or a log's (FrequencyResponse)
    error: object | None  # robust.ModelError
    model: PlantModel | None  # sampled convention, at dt_s
    dt_s: float | None
    path: str


@dataclass(frozen=True)
class Source:
    """What studio was started with: a plant file (as ``rdht tune --plant`` reads it) and, when
    there is one, the measured FRF behind it."""

    path: str | None
    kind: str  # "plant", "log", "frf", "none"
    plant_file: PlantFile | None
    measured: _Measured | None
    fit_quality: str | None = None
    reasons: tuple = ()
    error: str | None = None  # the one sentence of a file that cannot be read
    notes: tuple = field(default_factory=tuple)


def _plant_measured(pf: PlantFile, path: str) -> tuple[_Measured | None, tuple]:
    """The measured FRF behind a plant file and its model error, as ``rdht tune --plant``
    certifies from it (:func:`rdht.workflow.certify_design`: the FRF the file stores; for a
    version 1 file its source log, only while its sha256 matches); (None, why) otherwise."""
    from rdht import workflow

    dt = pf.sample_period_s or 1e-3
    c = workflow.certify_design(25.0, math.sqrt(0.5), dt, plant=pf, plant_path=path)
    if c.certificate is None:
        return None, (f"no certificate: {c.skipped or 'no measured FRF'}",)
    cert = c.certificate
    shown = pf.frf
    if shown is None:  # a version 1 file: the FRF of its log, for the plot (the certificate has its own)
        from rdht.ident.identify import identify_log

        res = identify_log(c.source, pf.source.get("input") or "T_d", pf.source.get("output") or "T_p", FIT_BAND_HZ)
        shown = res.coherence_frf if res.coherence_frf is not None else res.frf
    # a sampled-convention plant is certified at its own period; a continuous one (an FRF
    # file's fit) at the design's, its model the fit less half of that period (_cert_model)
    sampled = pf.convention == "sampled"
    return _Measured(shown, cert.error, cert.model if sampled else None, cert.dt_s if sampled else None, c.source), ()


def load_source(path: str | None, input_col: str = "T_d", output_col: str = "T_p") -> Source:
    """Read what studio was started with.

    Parameters
    ----------
    path : str or None
        A plant.json (``rdht identify --save``), a log (.csv, .mat, .npz) or an FRF file
        (freq_hz, re, im[, coherence]), identified into the plant file ``rdht identify --save``
        writes (:func:`rdht.workflow.identify_plant`, its default bands; a poor fit kept, and
        warned about). None: nothing loaded.
    input_col, output_col : str
        The log's input and output columns.

    Returns
    -------
    Source

    Raises
    ------
    InputError, OSError
        The file cannot be read (one sentence).
    """
    from rdht import workflow
    from rdht.ident import io as logs

    if path is None:
        return Source(None, "none", None, None)
    path = os.fspath(path)
    if path.lower().endswith(".json"):
        pf = load_plant(path)
        kind = "plant"
    else:
        found = workflow.identify_plant(path, input_col, output_col, FIT_BAND_HZ, allow_poor_fit=True)
        pf = found.plant_file
        kind = "frf" if logs.is_frf_file(path) else "log"
    measured, notes = _plant_measured(pf, path)
    q = pf.fit.get("fit_quality") if isinstance(pf.fit, dict) else None
    reasons = tuple(str(r) for r in pf.fit.get("reasons", [])) if q == "poor" else ()
    return Source(path, kind, pf, measured, q, reasons, notes=notes)


# ---------------------------------------------------------------------------------------------
# the computations
# ---------------------------------------------------------------------------------------------


def _num(x):
    """A float for JSON (None for NaN and infinities)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _list(a) -> list:
    a = np.asarray(a, dtype=float)
    return [None if not math.isfinite(v) else round(float(v), 9) for v in a]


def _db(h) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(h))


def _phase_deg(h) -> np.ndarray:
    return np.degrees(np.unwrap(np.angle(h)))


def _fresh(x):
    """A copy of a JSON-ready value whose dicts and lists are new (numbers and text are
    immutable, so shared): what a kept design hands out, so no caller can change the kept one."""
    if isinstance(x, dict):
        return {k: _fresh(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_fresh(v) for v in x]
    return x


def _fresh_export(kept: tuple) -> tuple[bytes, list[str]]:
    """A kept export (bytes, names) with the names as a new list."""
    return kept[0], list(kept[1])


class Studio:
    """A loaded source and the caches of its slow parts (the certificate's scans); thread-safe
    (designs are computed one at a time, certified-set scans one at a time beside them)."""

    def __init__(self, source: Source) -> None:
        self.source = source
        self._lock = threading.Lock()
        # the certified-set scans have their own lock: a design never waits for one
        self._cert_lock = threading.Lock()
        self._certified: dict = {}
        self._certifications = Memo(_PER_DESIGN_CACHE)
        # the delay ranges have their own lock too: a design never waits for one
        self._robust_lock = threading.Lock()
        self._delay_ranges = Memo(_PER_DESIGN_CACHE)
        # structure "auto"'s designs (its choice scans candidate filters), the designs as drawn,
        # the interaction reports and the export archives, kept per settings: the same settings
        # always give the same ones (a drawn design also per whether its certified set is known)
        self._auto_designs = Memo(_PER_DESIGN_CACHE)
        self._designs = Memo(_DESIGN_CACHE, copy=_fresh)
        self._interactions = Memo(_HRI_CACHE)
        self._exports = Memo(_EXPORT_CACHE, copy=_fresh_export)
        # Save's verdicts (save_refusal), kept per settings
        self._refusal_lock = threading.Lock()
        self._refusals = Memo(_PER_DESIGN_CACHE)

    # -- the source ------------------------------------------------------------------------
    def plant(self, dt_s: float) -> PlantModel:
        """The design model at ``dt_s``: what ``rdht tune --plant`` designs on."""
        if self.source.plant_file is None:
            raise InputError("no plant is loaded: open a plant.json, a log or an FRF file")
        return self.source.plant_file.sampled_plant(dt_s)

    def state(self) -> dict:
        """The page's first view: the source, the measured FRF with its fit, the fields' ranges."""
        s = self.source
        out = {
            "source": {"path": s.path, "kind": s.kind, "error": s.error, "notes": list(s.notes)},
            "fit": {"quality": s.fit_quality, "reasons": list(s.reasons)},
            "twin_hose_cm": TWIN_HOSE_M * 100,
            "export_targets": export_targets(),
        }
        if s.plant_file is None:
            out["plant"] = None
            return out
        pf = s.plant_file
        p = pf.plant
        out["plant"] = {
            "freq_hz": p.freq_hz,
            "zeta": p.zeta,
            "delay_ms": p.delay_s * 1e3,
            "gain": p.gain,
            "convention": pf.convention,
            "sample_period_s": pf.sample_period_s,
        }
        out["limits"] = field_limits(p.freq_hz)
        dt = pf.sample_period_s or 1e-3
        out["defaults"] = {
            # the paper's 25 Hz (0.78 of its plant's 32 Hz); for a plant slower than 29.4 Hz,
            # 0.75 of its frequency (below its resonance)
            "target_freq_hz": 25.0 if 0.85 * p.freq_hz > 25.0 else round(0.75 * p.freq_hz, 1),
            "target_zeta": round(math.sqrt(0.5), 4),
            "structure": "smith",
            "dt_ms": dt * 1e3,
            "torque_limit_nm": 19.6,
        }
        m = s.measured
        if m is not None:
            f = m.frf.freq_hz
            out["measured"] = {
                "freq_hz": _list(f),
                "mag_db": _list(_db(m.frf.response)),
                "phase_deg": _list(_phase_deg(m.frf.response)),
                "coherence": None if m.frf.coherence is None else _list(np.broadcast_to(m.frf.coherence, f.shape)),
            }
            grid = np.logspace(np.log10(max(f[0], 0.1)), np.log10(f[-1]), BODE_POINTS)
        else:
            out["measured"] = None
            grid = np.logspace(np.log10(BODE_LO_HZ), np.log10(min(0.45 / dt, 10 * p.freq_hz)), BODE_POINTS)
        h = _fit_response(pf, grid)
        out["model"] = {"freq_hz": _list(grid), "mag_db": _list(_db(h)), "phase_deg": _list(_phase_deg(h))}
        return out

    # -- one design ------------------------------------------------------------------------
    def certification(self, st: Settings):
        """The certificate ``rdht tune --plant SOURCE`` computes for these settings
        (:func:`rdht.workflow.certify_design`, at the design's period)."""
        from rdht import workflow

        # it depends on the target and the period only (the source is loaded once): kept per
        # those, so a Save after a Save (or after "save anyway") does not certify again
        key = (st.target_freq_hz, st.target_zeta, st.dt_s)
        with self._cert_lock:
            return self._certifications.get(
                key,
                lambda: workflow.certify_design(
                    st.target_freq_hz,
                    st.target_zeta,
                    st.dt_s,
                    plant=self.source.plant_file,
                    plant_path=self.source.path,
                ),
            )

    def _auto_certificate(self, dt_s: float):
        """The certificate structure "auto" compares candidates on: only its model error is
        used, which does not depend on the target, so that of one fixed target per sample
        period (kept by :meth:`certification`)."""
        return self.certification(Settings(25.0, math.sqrt(0.5), "smith", dt_s)).certificate

    def controller(self, st: Settings, design_only: bool = True, certificate=None):
        """The design ``rdht tune --plant SOURCE`` makes (for "auto", on the measured FRF's
        certificate when there is one: ``certificate``, or the one kept for its period)."""
        if st.structure == "auto" and certificate is None:
            ctl = self._auto_designs.get(
                (st, design_only), lambda: self._design_controller(st, design_only, self._auto_certificate(st.dt_s))
            )
            return ctl.copy()
        return self._design_controller(st, design_only, certificate)

    def _design_controller(self, st: Settings, design_only: bool, certificate):
        from rdht.control.controller import TorqueController

        return TorqueController.design(
            self.plant(st.dt_s),
            st.target_freq_hz,
            st.target_zeta,
            dt=st.dt_s,
            structure=st.structure,
            certificate=certificate if st.structure == "auto" else None,
            torque_limit=st.torque_limit_nm,
            design_only=design_only,
        )

    def design(self, st: Settings) -> dict:
        """Gains, closed-loop Bode against G_t, setpoint and input-disturbance steps (linear, on
        the model, per Nm), delay-free margins, robust index at the target, warnings: what a
        slider move redraws at once (the delay range follows apart, :meth:`delay_range`).

        Kept per settings and per whether the certified set it names is known yet (the one
        thing besides the settings that its answer depends on): asked again, the same dict, new.
        """
        with self._lock:
            chosen = st
            if st.structure == "auto":  # the set of the structure it chooses (its design is kept)
                chosen = dataclasses.replace(st, structure=self.controller(st).structure)
            cert_set = self._known_set(chosen)
            return self._designs.get((st, cert_set is not None), lambda: self._design(st, cert_set))

    def _design(self, st: Settings, cert_set: dict | None) -> dict:
        from rdht.control import analysis
        from rdht.control import structures as S
        from rdht.control.tuning import target_model, tune

        plant = self.plant(st.dt_s)
        ctl = self.controller(st)
        asked = st
        if st.structure == "auto":  # the rest is the chosen structure's (its F: ctl's)
            st = dataclasses.replace(st, structure=ctl.structure)
        dt = st.dt_s
        pid = ctl.pid
        kb = tune(plant, st.target_freq_hz, st.target_zeta)
        par = kb.to_parallel()
        # Bode: the sampled loop on the model, and G_t (8) with the loop's delay (the model's
        # sampled delay + the hold's half sample)
        f = np.logspace(np.log10(BODE_LO_HZ), np.log10(0.5 / dt), BODE_POINTS)
        f = f[f < 0.5 / dt * (1 - 1e-9)]
        t_model = target_model(plant, st.target_freq_hz, st.target_zeta)
        tau_c = plant.delay_s + 0.5 * dt
        gt = PlantModel(t_model.freq_hz, t_model.zeta, tau_c)
        cl = analysis.closed_loop_response(ctl, plant, f)
        dist = analysis.disturbance_response(ctl, plant, f)
        h_t = gt.frequency_response(f)
        # steps from rest, on the model (linear: no torque limit); lengths from the slowest poles
        n_sp = max(50, round(min(2.0, plant.delay_s + 8.0 / (st.target_zeta * 2 * math.pi * st.target_freq_hz)) / dt))
        peak, settling_s = _disturbance_settling(ctl, plant)
        # the disturbance step over summarize's record, shown to 1.5 x its 2 % settling time
        n_d = round((1.5 + plant.delay_s) / dt)
        if math.isfinite(settling_s):
            n_d = min(n_d, max(round(0.1 / dt), round(1.5 * settling_s / dt)))
        cfg = ctl.config
        lt = S.loop_transfer(cfg.pid, cfg.error_filter, cfg.predictor(), *S.plant_q(plant, dt))
        y_sp = lt.step_response("setpoint", n_sp)
        y_d = lt.step_response("disturbance", n_d)
        t_sp = np.arange(n_sp) * dt
        # G_t's step on a finer grid where the sample period is coarse
        t_fine = np.linspace(0.0, t_sp[-1], max(n_sp, 400))
        margins = analysis.delay_free_margins(kb, plant)
        index = self._index_at(st, plant, cert_set)
        warnings = self._warnings(st, plant, index)
        out = {
            "settings": _settings_dict(asked),
            "gains": {
                "kb_p": kb.kb_p,
                "kb_i": kb.kb_i,
                "kb_d": kb.kb_d,
                "Tf": kb.tf_s,
                "kp": par.kp,
                "ki": par.ki,
                "kd": par.kd,
                "c0": pid.c0,
                "r_i": pid.r_i,
                "r_f": pid.r_f,
                "a": pid.a,
            },
            "bode": {
                "freq_hz": _list(f),
                "loop_mag_db": _list(_db(cl)),
                "loop_phase_deg": _list(_phase_deg(cl)),
                "target_mag_db": _list(_db(h_t)),
                "target_phase_deg": _list(_phase_deg(h_t)),
                "disturbance_mag_db": _list(_db(dist)),
            },
            "setpoint_step": {
                "t_s": _list(t_sp),
                "y": _list(y_sp),
                "target_t_s": _list(t_fine),
                "target_y": _list(gt.step_response(t_fine)),
            },
            "disturbance_step": {"t_s": _list(np.arange(n_d) * dt), "y": _list(y_d)},
            "robustness": {
                "delay_model_ms": plant.delay_s * 1e3,
                "phase_margin_deg": _num(margins.phase_margin_deg),
                "crossover_hz": _num(margins.crossover_hz),
                "gain_margin": _num(margins.gain_margin),
                "phase_crossover_hz": _num(margins.phase_crossover_hz),
                "disturbance_peak_nm_per_nm": peak,
                "disturbance_settling_ms": _num(settling_s * 1e3),
            },
            "certificate": index,
            "warnings": warnings,
            "structure": ctl.structure,
            "structure_options": ctl.structure_options,
            "structure_choice": ctl.structure_choice,
        }
        return out

    def delay_range(self, st: Settings) -> dict:
        """The true plant delays the loop survives (ms) and its stability with the plant
        frequency 10 % off either way: the numbers ``rdht tune --plant SOURCE`` reports for the
        chosen structure (:func:`rdht.workflow.loop_robustness`, the same search).

        The slowest part of a design (a bracketing search of the stability edge), so the page
        asks for it after the plots are drawn; kept per design, and computed beside a design
        without blocking it.
        """
        key = dataclasses.replace(st, torque_limit_nm=0.0)  # the limit does not change the loop
        with self._robust_lock:
            found = self._delay_ranges.get(key, lambda: self._delay_range(st))
            return {**found, "settings": _settings_dict(st)}

    def _delay_range(self, st: Settings) -> dict:
        from rdht import workflow

        plant = self.plant(st.dt_s)
        with self._lock:
            ctl = self.controller(st)
        r = workflow.loop_robustness(ctl, plant, st.target_freq_hz)
        return {
            "settings": _settings_dict(st),
            "delay_model_ms": plant.delay_s * 1e3,
            "delay_min_ms": r.delay_min_s * 1e3,
            "delay_max_ms": r.delay_max_s * 1e3,
            "delay_max_searched": r.delay_max_searched,
            "delay_searched_ms": r.search_s * 1e3,
            "stable_with_freq_error": {"-10%": r.stable_freq_minus_10, "+10%": r.stable_freq_plus_10},
        }

    # -- the certificate ---------------------------------------------------------------------
    def _cert_dt(self, dt_s: float) -> float:
        m = self.source.measured
        return m.dt_s if m is not None and m.dt_s is not None else dt_s

    def _cert_model(self, dt_s: float) -> PlantModel | None:
        """The sampled model the certificate is relative to (the fit, at the log's period; for
        an FRF file, the continuous fit less half the design's sample period)."""
        m = self.source.measured
        if m is None or m.error is None:
            return None
        if m.model is not None:
            return m.model
        p = self.source.plant_file.plant
        if p.delay_s < dt_s / 2:
            return None
        return PlantModel(p.freq_hz, p.zeta, p.delay_s - dt_s / 2, p.gain)

    def _known_set(self, st: Settings) -> dict | None:
        """The certified set of these settings' damping, period and structure when its scan
        is done (:meth:`certified`), else None."""
        model = self._cert_model(st.dt_s)
        if model is None:
            return None
        return self._certified.get((st.target_zeta, self._cert_dt(st.dt_s), st.structure, model))

    def _index_at(self, st: Settings, plant: PlantModel, cert_set: dict | None) -> dict | None:
        """The robust index at the target (cheap: one evaluation), with ``cert_set``, the
        certified set when it is already known for this damping, period and structure (its scan
        is requested apart, :meth:`certified`, so that a slider move never waits for it)."""
        from rdht.control import robust

        model = self._cert_model(st.dt_s)
        if model is None:
            return None
        dt = self._cert_dt(st.dt_s)
        at = None
        if robust._feasible(model, st.target_freq_hz, st.target_zeta, dt, st.structure):
            ri = robust.robust_index(
                self.source.measured.error, model, st.target_freq_hz, st.target_zeta, dt, st.structure
            )
            at = {"index": ri.index, "tightest_freq_hz": ri.tightest_freq_hz}
        return {
            "source": self.source.measured.path,
            "safety": robust.SAFETY,
            "at_target": at,
            "certified": at is not None and at["index"] * robust.SAFETY <= 1.0,
            "set": cert_set,
        }

    def certified(self, target_zeta: float, dt_s: float, structure: str) -> dict | None:
        """The certified targets (Hz intervals) for a damping, period and structure (None for
        "auto": the structure it chooses depends on the target)."""
        if structure == "auto":
            return None
        with self._cert_lock:
            model = self._cert_model(dt_s)
            if model is None:
                return None
            return self._certified_set(target_zeta, self._cert_dt(dt_s), structure, model)

    def _certified_set(self, target_zeta: float, dt_s: float, structure: str, model: PlantModel) -> dict:
        key = (target_zeta, dt_s, structure, model)
        if key not in self._certified:
            self._certified[key] = certified_set(self.source.measured.error, model, target_zeta, dt_s, structure)
        return self._certified[key]

    def _warnings(self, st: Settings, plant: PlantModel, index: dict | None) -> list[dict]:
        out = []
        if index is not None and not index["certified"]:
            cs = index["set"]
            f = st.target_freq_hz
            why = (
                f"robust index {index['at_target']['index']:.3g} > 1/{index['safety']:g}"
                if index["at_target"] is not None
                else "no design of this structure for the certificate's model"
            )
            if cs is not None and cs["intervals_hz"]:
                spans = ", ".join(f"{lo:.2f}-{hi:.2f} Hz" for lo, hi in cs["intervals_hz"])
                where = "above" if f > cs["intervals_hz"][-1][1] else "outside"
                kind = "above_certified" if where == "above" else "outside_certified"
                text = f"the target {f:g} Hz is {where} the certified set ({spans})"
            elif cs is not None:
                kind, text = "above_certified", f"the target {f:g} Hz is not certified (no target is)"
            else:
                kind, text = "not_certified", f"the target {f:g} Hz is not certified"
            out.append(
                {
                    "kind": kind,
                    "text": f"{text} that {index['source']} gives for {st.structure} ({why}, small-gain test "
                    "with the measured model error): the loop may be unstable on the real plant",
                }
            )
        if st.target_freq_hz >= plant.freq_hz:
            out.append(
                {
                    "kind": "at_plant_frequency",
                    "text": f"the target frequency {st.target_freq_hz:g} Hz is at or above the plant's natural "
                    f"frequency {plant.freq_hz:g} Hz: the design cancels the plant poles and asks the motor "
                    f"to drive the transmission faster than its resonance (large, noise-sensitive gains)",
                }
            )
        if self.source.fit_quality == "poor":
            reasons = "; ".join(self.source.reasons) or "no reason recorded"
            out.append(
                {
                    "kind": "poor_fit",
                    "text": f"{self.source.path} holds a fit marked poor ({reasons}); the design is only as good "
                    "as that model",
                }
            )
        return out

    # -- the twin --------------------------------------------------------------------------
    def twin(self, st: Settings, hose_cm: float = TWIN_HOSE_M * 100, seed: int = 0) -> dict:
        """A 1 Nm setpoint step and a 1 Nm input-disturbance step on the twin of the paper's
        bench (clamped output, sensor noise), the controller at its torque limit."""
        with self._lock:
            return twin_steps(self.controller(st, design_only=False), hose_cm, seed)

    # -- interaction -----------------------------------------------------------------------
    def interaction(self, st: Settings, human: str = "elbow") -> dict:
        """What ``rdht hri ctl.json --json`` reports for the ctl.json these settings save: the
        passivity of the port and the coupled-stability region over the ``human`` envelope
        (elbow or wrist), with the design's predictor model and the twin's output side at its
        default hose (:data:`TWIN_HOSE_M`, viscous friction only), the CLI's calls and defaults."""
        from rdht.control import interaction
        from rdht.twin import human as human_ranges

        if human not in human_ranges.ENVELOPES:
            raise InputError(f"human must be one of {', '.join(human_ranges.ENVELOPES)}, got {human!r:.40}")
        envelope = interaction.ArmEnvelope(human, **human_ranges.ENVELOPES[human])
        with self._lock:
            return self._interactions.get((st, human), lambda: self._interaction(st, envelope)).to_dict()

    def _interaction(self, st: Settings, envelope):
        from rdht.control import interaction
        from rdht.twin.hri import output_side
        from rdht.twin.params import paper_bench

        ctl = self.controller(st)
        if ctl.model is None:
            raise InputError(f"the {st.structure} design has no predictor model to analyse the interaction on")
        model = interaction.JointModel(ctl.model, output_side(paper_bench(TWIN_HOSE_M), math.inf))
        report = interaction.analyze(model, ctl, envelope, n_grid=HRI_GRID)
        return dataclasses.replace(
            report,
            source=f"model: the design's predictor model, the twin's output side ({TWIN_HOSE_M * 100:g} cm hose)",
        )

    # -- files -----------------------------------------------------------------------------
    def save_refusal(self, st: Settings, ctl=None, certification=None) -> str | None:
        """Why ``rdht tune --plant SOURCE --save`` would refuse these settings without --force,
        or None: :func:`rdht.workflow.save_refusal` on the certificate ``rdht tune`` computes
        for this plant file (:func:`rdht.workflow.certify_design`, at the design's period)."""
        from rdht import workflow

        c = self.certification(st) if certification is None else certification
        ctl = self.controller(st) if ctl is None else ctl
        plant = self.plant(st.dt_s)
        sets = source = None
        if c.certificate is not None:
            source = c.source
            mt = workflow.structure_max_target(
                c.certificate, ctl.structure, ctl.structure_options, st.target_zeta, st.dt_s
            )
            sets = list(mt.intervals)
        return workflow.save_refusal(
            ctl,
            plant,
            st.target_freq_hz,
            st.target_zeta,
            certified_target_freq_hz=sets,
            certificate_source=source,
        )

    def save_ctl(self, st: Settings, path: str, force: bool = False) -> str | None:
        """Write ctl.json for these settings at ``path``: what ``rdht tune --save`` writes (the
        same design call, the same writer), atomically.

        A design :meth:`save_refusal` refuses is not written (InputError, nothing on disk)
        unless ``force``; then it is written and the reason returned (None otherwise).
        """
        c = self.certification(st)
        # the design the page shows ("auto" compares its candidates on the kept certificate's
        # model error, which does not depend on the target)
        ctl = self.controller(st)
        # the settings fix the design and its certificate (the source is loaded once): the
        # verdict is kept per settings, so "save anyway" after a refusal does not judge again
        with self._refusal_lock:
            refusal = self._refusals.get(st, lambda: self.save_refusal(st, ctl, c))
        if refusal is not None and not force:
            raise InputError(f"not saved: {refusal}; tick 'save anyway' to save it anyway")
        ctl.save(path)
        return refusal

    def export_zip(self, st: Settings) -> tuple[bytes, list[str]]:
        """The generated code (C99, Structured Text and, where the exporter exists, an FMU) as a
        zip archive, and the names inside it: :func:`export_zip` of these settings' design,
        kept per settings (the archive is a function of the design alone; the FMU is compiled
        once for an export asked again, to another path)."""

        def build() -> tuple[bytes, tuple[str, ...]]:
            data, names = export_zip(self.controller(st))
            return data, tuple(names)

        return self._exports.get(st, build)


def _settings_dict(st: Settings) -> dict:
    """The settings as the page's fields name them (Hz, ms, Nm)."""
    return {
        "target_freq_hz": st.target_freq_hz,
        "target_zeta": st.target_zeta,
        "structure": st.structure,
        "dt_ms": st.dt_s * 1e3,
        "torque_limit_nm": st.torque_limit_nm,
    }


def _disturbance_settling(ctl, plant: PlantModel) -> tuple[float, float]:
    """(peak, 2 % settling time s) of the loop's response to a 1 Nm input-disturbance step on
    the model over 1.5 s after its delay, as :func:`rdht.control.structures.summarize` states
    them for ``rdht tune`` (NaN settling when not settled by then)."""
    from rdht.control import structures as S

    dt = ctl.dt
    y, exact = S.disturbance_step(
        ctl.pid, ctl.config.error_filter, plant.discretize(dt), max(1, round((1.5 + plant.delay_s) / dt))
    )
    peak = float(np.max(np.abs(y)))
    out = np.nonzero(np.abs(y) > 0.02 * peak)[0]
    settled = exact and math.isfinite(peak) and peak > 0 and out.size and out[-1] < y.size - 1
    return peak, float((out[-1] + 1) * dt if settled else math.nan)


def _fit_response(pf: PlantFile, freq_hz) -> np.ndarray:
    """The plant file's model at ``freq_hz`` in its own convention (sampled: the ZOH-sampled
    model at its sample period, below that Nyquist)."""
    f = np.asarray(freq_hz, float)
    if pf.convention == "sampled" and pf.sample_period_s:
        h = np.full(f.shape, np.nan + 0j)
        ok = f < 0.5 / pf.sample_period_s
        h[ok] = pf.plant.discretize(pf.sample_period_s).frequency_response(f[ok])
        return h
    return pf.plant.frequency_response(f)


def certified_set(error, model: PlantModel, target_zeta: float, dt_s: float, structure: str) -> dict:
    """The targets w_t (Hz) whose design has robust index <= 1 / SAFETY, as the library states
    them (:attr:`rdht.control.robust.MaxTarget.intervals`, each edge to CERT_RESOLUTION_HZ), and
    its maximum target (the upper edge of the first interval, what ``rdht tune`` warns against)."""
    from rdht.control import robust

    lo, hi = CERT_SEARCH_HZ[0], min(CERT_SEARCH_HZ[1], 0.2 / dt_s)
    mt = robust.max_target(
        error, model, target_zeta, dt_s, structure, search_hz=(lo, hi), resolution_hz=CERT_RESOLUTION_HZ
    )
    return {
        "intervals_hz": [[float(a), float(b)] for a, b in mt.intervals],
        "max_target_freq_hz": _num(mt.max_target_freq_hz),
        "search_hz": [lo, hi],
        "structure": structure,
        "target_zeta": target_zeta,
    }


class _WithInputDisturbance:
    """A controller whose command gets a disturbance added at the plant input, sample by
    sample (the twin's external-controller path steps it once per tick)."""

    def __init__(self, ctl, disturbance: np.ndarray) -> None:
        self._ctl = ctl
        self._d = disturbance
        self._k = 0
        self.dt = ctl.dt

    def copy(self):
        """A fresh copy (the twin copies its controller before a run)."""
        return _WithInputDisturbance(self._ctl.copy(), self._d)

    def prime(self, command: float) -> None:
        """Put the controller at rest at ``command``, Nm."""
        self._ctl.prime(command)

    def step(self, setpoint: float, measurement: float) -> float:
        """The controller's command for one sample, plus this sample's disturbance, Nm."""
        d = self._d[self._k] if self._k < self._d.size else 0.0
        self._k += 1
        return self._ctl.step(setpoint, measurement) + d


#: samples of rest before the twin's steps, and their lengths, s
TWIN_PRE_S = 0.05
TWIN_SETPOINT_S = 0.4
TWIN_DISTURBANCE_S = 1.0


def twin_steps(ctl, hose_cm: float, seed: int = 0) -> dict:
    """Setpoint step and input-disturbance step (1 Nm each, after TWIN_PRE_S at rest) of ``ctl``
    on the twin (:class:`rdht.twin.Bench`, clamped output), as measured T_p."""
    from rdht.twin import Bench, clamped

    if not (10.0 <= hose_cm <= 2000.0):
        raise InputError(f"hose_cm must lie between 10 and 2000 cm, got {hose_cm:g}")
    bench = Bench.with_hose(hose_cm / 100.0, seed=seed)
    if abs(bench.dt - ctl.dt) > 1e-15:
        raise InputError(
            f"the twin runs at dt = {bench.dt * 1e3:g} ms; set the sample period to it to run the design there"
        )
    dt = bench.dt
    pre = round(TWIN_PRE_S / dt)
    n_sp = pre + round(TWIN_SETPOINT_S / dt)
    sp = np.concatenate([np.zeros(pre), np.ones(n_sp - pre)])
    log_sp = bench.run(clamped(bench.params), controller=ctl, setpoint=sp)
    n_d = pre + round(TWIN_DISTURBANCE_S / dt)
    d = np.concatenate([np.zeros(pre), np.ones(n_d - pre)])
    log_d = bench.run(clamped(bench.params), controller=_WithInputDisturbance(ctl, d), setpoint=np.zeros(n_d))
    return {
        "hose_cm": hose_cm,
        "setpoint_step": {"t_s": _list((np.arange(n_sp) - pre) * dt), "y": _list(log_sp["T_p"])},
        "disturbance_step": {"t_s": _list((np.arange(n_d) - pre) * dt), "y": _list(log_d["T_p"])},
    }


@functools.cache
def export_targets() -> tuple[str, ...]:
    """What Export writes: C99 and Structured Text, and an FMU where ``rdht.export.fmu`` exists."""
    import importlib.util

    return ("c", "st") + (("fmu",) if importlib.util.find_spec("rdht.export.fmu") is not None else ())


#: the FMU's model name in the export (``rdht export ctl.json --target fmu`` names it after the file)
FMU_NAME = "ctl"


def export_zip(ctl) -> tuple[bytes, list[str]]:
    """C99 (c/), Structured Text (st/) and, where :mod:`rdht.export.fmu` exists, an FMI 3.0
    co-simulation FMU (fmu/) of ``ctl`` in one zip archive, from the exporters of ``rdht
    export``; the names inside."""
    from rdht import workflow

    files = {
        f"{target}/{name}": data
        for target in export_targets()
        for name, data in workflow.export_files(ctl, target, name=FMU_NAME).items()
    }
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(files):
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, files[name])  # text, or the FMU's bytes
    return buf.getvalue(), sorted(files)
