"""The paper's experiments (SPEC sec. 5) run on the twin, exactly as on the bench.

Each function runs one experiment through the real controller at 1 kHz and returns a frozen
result holding the data behind a figure and the numbers it yields. The chain is the user's:
clamped chirps -> FRF -> fit (the project's one fitting code) -> tuning (7) -> Smith-predictor
controller -> closed-loop and human-interaction tests. Every run draws its sensor noise from
its own stream, derived from the run's seed and the run's name (:meth:`Config.bench`), so
adding, removing or reordering runs never changes another run's data.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from rdht.control import analysis
from rdht.control.controller import TorqueController
from rdht.control.tuning import target_model, tune
from rdht.ident import excitation
from rdht.ident.fit import FitResult, fit_family
from rdht.ident.frf import FrequencyResponse, estimate_frf, log_grid, spread
from rdht.model import constants as C
from rdht.model.plant import PlantModel
from rdht.twin import POSTURES, Bench, TwinParams, clamped, hand, imposed_motion, paper_bench
from rdht.twin.checks import vibration_index

# the paper's target (sec. IV), which the paper's experiments design for
ZETA_T = C.PAPER_TARGET_ZETA
W_T_HZ = C.PAPER_TARGET_FREQ_HZ
FS_HZ = 1000.0


def stream_seed(seed: int, name: str) -> int:
    """An integer seed for the run called ``name``: a :class:`numpy.random.SeedSequence` of
    the run's seed, spawned by the bytes of the name, so every name has its own stream."""
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=tuple(name.encode("utf-8")))
    return int(ss.generate_state(1, np.uint64)[0])


@dataclass(frozen=True)
class Config:
    """What a run does. ``quick`` (what CI runs) shortens only the open-loop identification of
    fig. 3 (two records of 5 s per hose instead of nine of 20 s), the one costly part; every test
    that carries a verdict beyond Table I runs the same protocol in both, so both give the same
    verdicts."""

    quick: bool = False
    seed: int = 0
    closed_loop_chirp_s: float = 20.0  # chirp setpoints of figs. 5-7
    step_repeats: int = 20  # ensemble of the averaged steps of figs. 5-6
    hold_s: float = 16.0  # sine tracking of fig. 9
    backdrive_cycles: int = 3  # after a first cycle that is dropped, fig. 8
    settling_seeds: int = 10  # one noisy step per seed, as on the bench
    vibration_hold_s: float = 2.0  # steady hold after a step, for the spectrum around the mode
    # the bench's physical parameters (a twin file's); each experiment sets its own hose length
    # (the paper's 100/150/200 cm). None: the paper's bench
    twin: TwinParams | None = None

    @property
    def params(self) -> TwinParams:
        """The bench's parameters at the paper's main hose length (150 cm)."""
        return (self.twin or paper_bench()).with_hose(1.5)

    @property
    def chirp_s(self) -> float:
        """Length of each open-loop identification chirp (fig. 3, Table I)."""
        return 5.0 if self.quick else 20.0

    @property
    def family(self) -> tuple[tuple[float, float], ...]:
        """(bias, amplitude) in Nm of each identification record."""
        biases = (0.0, 1.0) if self.quick else (0.0, 0.5, 1.0)
        amps = (0.5,) if self.quick else (0.35, 0.5, 0.75)
        return tuple((b, a) for b in biases for a in amps)

    def bench(self, name: str, hose_m: float = 1.5, noise: bool = True) -> Bench:
        """A bench for the run ``name``: its sensor errors and noise come from the run's own stream
        (each run as if the sensors were re-zeroed before it, within their datasheet bounds)."""
        return Bench(self.params.with_hose(hose_m), seed=stream_seed(self.seed, name), noise=noise)


def _frf(u, y, grid=None) -> FrequencyResponse:
    return estimate_frf(u, y, FS_HZ, freq_hz=grid, warn=False)


def _same_grid(frfs) -> bool:
    return all(f.freq_hz.size == frfs[0].freq_hz.size for f in frfs)


def plot_grid() -> np.ndarray:
    """The frequency grid (Hz) every figure's FRF is estimated on: 1-100 Hz, log-spaced."""
    return log_grid(1.0, 100.0, 60)


# ---------------------------------------------------------------------------------------------
# fig. 3 and Table I: clamped open-loop families
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BandSpread:
    """The spread of a family's |P_p| and phase over one band: the largest deviation of any record
    from the family median (relative in magnitude, degrees in phase)."""

    f_lo_hz: float
    f_hi_hz: float
    max_rel_mag_dev: float
    max_phase_dev_deg: float


@dataclass(frozen=True, eq=False)
class SecondPeak:
    """The largest excess of a measured |P| over the identified model in 80-100 Hz."""

    freq_hz: float
    ratio_to_model: float  # |P| / |model|
    excess_abs: float  # |P| - |model|, in the figure's units


@dataclass(frozen=True, eq=False)
class OpenLoopFamily:
    """Fig. 3 and Table I for one hose length: the clamped chirps of the bias x amplitude family,
    their FRFs, the joint fits in both delay conventions, each record's fit, the linearity and
    the second resonance."""

    hose_cm: int
    family: tuple  # (bias, amplitude) per record, Nm
    frf_p: tuple  # FRFs on the plot grid, per record
    frf_o: tuple
    fit_paper: FitResult  # continuous convention (the paper's Table I)
    fit_design: FitResult  # sampled convention (what the predictor needs)
    fits_each: tuple
    linearity: tuple  # BandSpread per band
    spread_abs_to_60_hz: float  # largest | |P_p| - family median | below 60 Hz, abs units
    second_peak_o: SecondPeak  # of the dedicated record (see SECOND_PEAK_RECORD)
    second_peak_p: SecondPeak


def _second_peak(frf: FrequencyResponse, fit: FitResult) -> SecondPeak:
    m = (frf.freq_hz >= 80.0) & (frf.freq_hz <= 100.0)
    mag = frf.magnitude[m]
    model = np.abs(fit.model_response(frf.freq_hz[m]))
    i = int(np.argmax(mag / model))
    return SecondPeak(float(frf.freq_hz[m][i]), float(mag[i] / model[i]), float(mag[i] - model[i]))


# The second resonance (80-100 Hz) is read off one record of fixed length and excitation, the
# same in the quick and the full run, so its verdict does not depend on the family's size:
# (duration s, amplitude Nm, bias Nm)
SECOND_PEAK_RECORD = (20.0, 0.5, 0.0)


def open_loop_family(hose_cm: int, cfg: Config, progress=None) -> OpenLoopFamily:
    """Fig. 3 / Table I for ``hose_cm``: one clamped 0-100 Hz chirp per (bias, amplitude) of
    ``cfg.family``, fitted jointly by the paper's criterion (continuous model) and in the sampled
    convention the controller is designed from, and one more record for the second resonance."""

    native_p, grid_p, grid_o, lin_records = [], [], [], []
    grid = plot_grid()
    for bias, amp in cfg.family:
        bench = cfg.bench(f"fig3/L{hose_cm}/bias{bias:g}/amp{amp:g}", hose_cm / 100.0)
        log = bench.chirp(0.0, 100.0, cfg.chirp_s, amp, bias)
        lin_records.append((log["T_d"], log["T_p"]))
        native_p.append(_frf(log["T_d"], log["T_p"]))
        grid_p.append(_frf(log["T_d"], log["T_p"], grid))
        grid_o.append(_frf(log["T_d"], log["T_o"], grid))
        if progress:
            progress()
    fam = fit_family(native_p, (1.0, 80.0), model="continuous")
    design = fit_family(native_p, (1.0, 80.0), each=False, model="sampled")["joint"]
    # linearity on wide bands (8 per decade), so sensor noise averages out at 1 Hz
    coarse = log_grid(1.0, 60.0, 8)
    lin_frfs = [_frf(u, y, coarse) for u, y in lin_records]
    lin = spread(lin_frfs, [(1, 10), (10, 30), (30, 60.01)]) if _same_grid(lin_frfs) else []
    mags = np.array([f.magnitude for f in grid_p]) if _same_grid(grid_p) else np.full((1, 1), np.nan)
    below = grid_p[0].freq_hz <= 60.0
    spread_abs = (
        float(np.max(np.abs(mags[:, below] - np.median(mags[:, below], axis=0)))) if mags.shape[1] > 1 else math.nan
    )
    dur, amp, bias = SECOND_PEAK_RECORD
    log = cfg.bench(f"fig3/L{hose_cm}/second-resonance", hose_cm / 100.0).chirp(0.0, 100.0, dur, amp, bias)
    peak_o, peak_p = (_second_peak(_frf(log["T_d"], log[ch], grid), fam["joint"]) for ch in ("T_o", "T_p"))
    return OpenLoopFamily(
        hose_cm,
        tuple(cfg.family),
        tuple(grid_p),
        tuple(grid_o),
        fam["joint"],
        design,
        tuple(fam["each"]),
        tuple(BandSpread(**b) for b in lin),
        spread_abs,
        peak_o,
        peak_p,
    )


# ---------------------------------------------------------------------------------------------
# signal metrics used by the closed-loop experiments
# ---------------------------------------------------------------------------------------------

# the twin's own band for its vibration metric: above the closed loop's bandwidth
VIBRATION_BAND_HZ = tuple(inspect.signature(vibration_index).parameters["band_hz"].default)
VIBRATION_CHANNELS = ("T_o", "T_d")  # the load-cell torque the user feels, and the command


@dataclass(frozen=True, eq=False)
class HoldVibration:
    """A steady hold after a step, per target: the twin's vibration metric of the load-cell
    torque and of the command (:func:`rdht.twin.checks.vibration_index`), with their spectra."""

    output: object  # twin.checks.Vibration of T_o
    command: object  # twin.checks.Vibration of T_d
    freq_hz: np.ndarray
    output_asd: np.ndarray  # amplitude spectral density of T_o, Nm/sqrt(Hz) (Welch, 0.25 s Hann)
    command_asd: np.ndarray


def _asd(x) -> tuple[np.ndarray, np.ndarray]:
    f, psd = signal.welch(np.asarray(x, float), fs=FS_HZ, nperseg=int(0.25 * FS_HZ), detrend="linear")
    return f, np.sqrt(psd)


def dead_time_s(t_s, y, model: PlantModel, level: float = 0.05) -> float:
    """Time delay of a measured unit step: its first crossing of ``level`` minus that of the
    delay-free ``model`` (both linearly interpolated between samples), so a slower rise is not
    read as delay."""

    def cross(t, v):
        i = np.nonzero(v >= level)[0]
        if i.size == 0:
            return math.nan
        k = int(i[0])
        if k == 0:
            return float(t[0])
        return float(t[k - 1] + (level - v[k - 1]) / (v[k] - v[k - 1]) * (t[k] - t[k - 1]))

    tf = np.arange(0.0, 0.05, 1e-5)
    return cross(np.asarray(t_s), np.asarray(y)) - cross(tf, model.delay_free().step_response(tf))


# ---------------------------------------------------------------------------------------------
# closed-loop experiments on the clamped bench
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CaseMetrics:
    """The numbers of one closed-loop (or open-loop) case: its averaged step's metrics, its FRF's
    resonance peak and bandwidth, and, with a target, the same of G_t and the deviation from it."""

    overshoot_percent: float
    settling_time_s: float  # 2 % band of the ensemble-averaged step
    rise_time_s: float
    dead_time_s: float  # see dead_time_s()
    peak_abs_20_45_hz: float  # largest |T_p / T_sp| near the resonance
    bandwidth_hz: float
    target_overshoot_percent: float = math.nan  # G_t's own, theory
    target_settling_time_s: float = math.nan
    target_bandwidth_hz: float = math.nan
    rms_vs_target: float = math.nan
    max_abs_dev_to_25_hz: float = math.nan  # max | |T_p/T_sp| - |G_t| | over 1-25 Hz


@dataclass(frozen=True, eq=False)
class ClosedLoopCase:
    """One case of figs. 5-6: its FRF, its ensemble-averaged step, their metrics, and whether the
    loop is stable on the design model."""

    label: str
    target: PlantModel | None
    frf: FrequencyResponse
    step_t_s: np.ndarray
    step: np.ndarray  # ensemble-averaged measured T_p for a 1 Nm step (step at t = 0)
    metrics: CaseMetrics
    stable: bool = True


STEP_PRE = 50  # samples before the step


def _run(bench: Bench, controller: TorqueController | None, sp: np.ndarray, condition=None):
    cond = condition or clamped(bench.params)
    if controller is None:
        return bench.run(cond, commands=sp)
    return bench.run(cond, controller=controller, setpoint=sp)


def _step_response(bench: Bench, controller: TorqueController | None, repeats: int, n: int = 600):
    """Ensemble average of ``repeats`` measured 1 Nm steps, zero-phase low-passed at 150 Hz
    (noise clean-up well above the 25-40 Hz dynamics)."""
    sp = np.concatenate([np.zeros(STEP_PRE), np.ones(n)])
    runs = [_run(bench, controller, sp)["T_p"][STEP_PRE:] for _ in range(repeats)]
    mean = analysis.zero_phase_lowpass(np.mean(runs, axis=0), FS_HZ, 150.0)
    return np.arange(n) / FS_HZ, mean


def _chirp_frf(
    bench: Bench, controller: TorqueController | None, cfg: Config, out: str = "T_p", condition=None
) -> FrequencyResponse:
    sp = excitation.chirp(0.0, 100.0, cfg.closed_loop_chirp_s, 0.5).value
    return _frf(sp, _run(bench, controller, sp, condition)[out], plot_grid())


def _case(label, ctl, design_plant, target, frf, t, y) -> ClosedLoopCase:
    m = analysis.step_metrics(t, y)
    f = frf.freq_hz
    near = (f > 20) & (f < 45)
    kw = {}
    model = design_plant if target is None else target
    if target is not None:
        tf = np.arange(0, t[-1], 1e-5)
        mt = analysis.step_metrics(tf, target.step_response(tf))
        ft = np.geomspace(1.0, 100.0, 4000)
        low = f <= 25.0
        kw = {
            "target_overshoot_percent": mt.overshoot_percent,
            "target_settling_time_s": mt.settling_time_s,
            "target_bandwidth_hz": analysis.bandwidth_hz(ft, target.frequency_response(ft)),
            "rms_vs_target": float(np.sqrt(np.mean((y - target.step_response(t)) ** 2))),
            "max_abs_dev_to_25_hz": float(
                np.max(np.abs(frf.magnitude[low] - np.abs(target.frequency_response(f[low]))))
            ),
        }
    metrics = CaseMetrics(
        overshoot_percent=m.overshoot_percent,
        settling_time_s=m.settling_time_s,
        rise_time_s=m.rise_time_s,
        dead_time_s=dead_time_s(t, y, model),
        peak_abs_20_45_hz=float(np.max(frf.magnitude[near])),
        bandwidth_hz=analysis.bandwidth_hz(f, frf.response),
        **kw,
    )
    stable = True if ctl is None else bool(analysis.is_stable(ctl, design_plant))
    return ClosedLoopCase(label, target, frf, t, y, metrics, stable)


def design_controller(plant: PlantModel, target_freq_hz=W_T_HZ, target_zeta=ZETA_T, smith=True) -> TorqueController:
    """The paper's controller for ``plant``: the gains of (7) for the target, with or without the
    Smith predictor."""

    return TorqueController.design(plant, target_freq_hz=target_freq_hz, target_zeta=target_zeta, smith=smith)


@dataclass(frozen=True, eq=False)
class SmithComparison:
    """Fig. 5: open loop, PID without predictor, PID with predictor, target G_t."""

    cases: dict  # "open" | "no_smith" | "smith" -> ClosedLoopCase
    target: PlantModel
    plant: PlantModel


def smith_comparison(design_plant: PlantModel, cfg: Config, progress=None) -> SmithComparison:
    """Fig. 5: closed-loop chirp FRF and averaged 1 Nm step of the open loop, the PID without and
    the PID with the predictor, all designed from ``design_plant``."""

    target = target_model(design_plant, W_T_HZ, ZETA_T)
    cases = {}
    for key, label, ctl in (
        ("open", "Open-loop", None),
        ("no_smith", "Closed-loop, without Smith predictor", design_controller(design_plant, smith=False)),
        ("smith", "Closed-loop, with Smith predictor", design_controller(design_plant)),
    ):
        frf = _chirp_frf(cfg.bench(f"fig5/{key}/chirp"), ctl, cfg)
        t, y = _step_response(cfg.bench(f"fig5/{key}/step"), ctl, cfg.step_repeats)
        cases[key] = _case(label, ctl, design_plant, None if ctl is None else target, frf, t, y)
        if progress:
            progress()
    return SmithComparison(cases, target, design_plant)


# ---------------------------------------------------------------------------------------------
# settling: one noisy step per seed, as the bench records it
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SettlingStudy:
    """Settling of one measured step per noise seed, open loop and with the predictor.

    The assumption (the paper does not state its definition): settling into a +/- ``band``
    band around the step's own final value (mean of its last 0.3 s, so sensor offsets do not
    count), of the measured T_p low-passed at 150 Hz zero-phase as the figures draw it."""

    band: float
    record_s: float
    open_s: tuple  # per seed
    closed_s: tuple
    reduction_percent: tuple
    noise_free_open_s: dict  # band -> settling without sensor noise
    noise_free_closed_s: dict
    noise_rms_nm: float  # RMS of the measured T_p about its final value, last 0.3 s, open loop
    open_2pct_s: tuple = ()  # the same records in a 2 % band (NaN: never settled in the record)
    closed_2pct_s: tuple = ()


SETTLING_BAND = 0.05
SETTLING_RECORD_S = 1.5


def _settling(y: np.ndarray, band: float) -> float:
    pre = STEP_PRE
    z = y - np.mean(y[:pre])
    z = analysis.zero_phase_lowpass(z, FS_HZ, 150.0)[pre:]
    final = float(np.mean(z[-300:]))
    return analysis.step_metrics(np.arange(z.size) / FS_HZ, z, final=final, band=band).settling_time_s


def settling_study(design_plant: PlantModel, cfg: Config, progress=None) -> SettlingStudy:
    """Fig. 5's settling as the bench measures it: one noisy 1 Nm step per seed, open loop and
    with the predictor, in the assumed band and in a 2 % band, and one noise-free step each."""
    n = int(SETTLING_RECORD_S * FS_HZ)
    sp = np.concatenate([np.zeros(STEP_PRE), np.ones(n)])
    ctl = design_controller(design_plant)
    opened, closed, resid, o2, c2 = [], [], [], [], []
    for i in range(cfg.settling_seeds):
        yo = _run(cfg.bench(f"settling/open/{i}"), None, sp)["T_p"]
        yc = _run(cfg.bench(f"settling/smith/{i}"), ctl, sp)["T_p"]
        opened.append(_settling(yo, SETTLING_BAND))
        closed.append(_settling(yc, SETTLING_BAND))
        o2.append(_settling(yo, 0.02))
        c2.append(_settling(yc, 0.02))
        resid.append(float(np.std(yo[-300:])))
        if progress:
            progress()
    nf_o = _run(cfg.bench("settling/open/noise-free", noise=False), None, sp)["T_p"]
    nf_c = _run(cfg.bench("settling/smith/noise-free", noise=False), ctl, sp)["T_p"]
    bands = (0.02, SETTLING_BAND)
    red = tuple(100.0 * (1.0 - c / o) for o, c in zip(opened, closed, strict=True))
    return SettlingStudy(
        SETTLING_BAND,
        SETTLING_RECORD_S,
        tuple(opened),
        tuple(closed),
        red,
        {b: _settling(nf_o, b) for b in bands},
        {b: _settling(nf_c, b) for b in bands},
        float(np.median(resid)),
        tuple(o2),
        tuple(c2),
    )


# ---------------------------------------------------------------------------------------------
# fig. 6: target sweeps, and the vibration of a steady hold
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TargetSweeps:
    """Fig. 6: one closed-loop case per target frequency and per target damping, and the vibration
    of a steady hold per target frequency."""

    freq: dict  # w_t (Hz) -> ClosedLoopCase, xi_t = 0.707
    zeta: dict  # xi_t -> ClosedLoopCase, w_t = 25 Hz
    vibration: dict  # w_t (Hz) -> HoldVibration of a steady 1 Nm hold


FREQ_SWEEP_HZ = (10.0, 15.0, 20.0, 25.0, 30.0)
ZETA_SWEEP = (0.4, 0.7, 1.0, 1.3)
VIBRATION_TARGETS_HZ = (20.0, 25.0, 30.0)


def target_sweeps(design_plant: PlantModel, cfg: Config, progress=None) -> TargetSweeps:
    """Fig. 6: w_t sweep at xi_t = 0.707 and xi_t sweep at w_t = 25 Hz; and a steady 1 Nm hold
    per w_t in :data:`VIBRATION_TARGETS_HZ`, whose spectrum around the mode is the vibration."""
    out = {"freq": {}, "zeta": {}}
    for kind, values in (("freq", FREQ_SWEEP_HZ), ("zeta", ZETA_SWEEP)):
        for v in values:
            wt, xt = (v, ZETA_T) if kind == "freq" else (W_T_HZ, v)
            ctl = design_controller(design_plant, wt, xt)
            target = target_model(design_plant, wt, xt)
            name = f"fig6/{kind}/{v:g}"
            frf = _chirp_frf(cfg.bench(name + "/chirp"), ctl, cfg)
            t, y = _step_response(cfg.bench(name + "/step"), ctl, cfg.step_repeats)
            out[kind][v] = _case(f"{wt:g} Hz, {xt:.2f}", ctl, design_plant, target, frf, t, y)
            if progress:
                progress()
    vib = {}
    n = int(cfg.vibration_hold_s * FS_HZ)
    skip = STEP_PRE + 500  # the hold follows a 1 Nm step; its first 0.5 s (the transient) is dropped
    for wt in VIBRATION_TARGETS_HZ:
        ctl = design_controller(design_plant, wt, ZETA_T)
        log = _run(cfg.bench(f"vibration/{wt:g}"), ctl, np.concatenate([np.zeros(STEP_PRE), np.ones(n + 500)]))
        v_out, v_cmd = (vibration_index(log, ch, VIBRATION_BAND_HZ, skip_s=skip / FS_HZ) for ch in VIBRATION_CHANNELS)
        f, a_out = _asd(log["T_o"][skip:])
        vib[wt] = HoldVibration(v_out, v_cmd, f, a_out, _asd(log["T_d"][skip:])[1])
    return TargetSweeps(out["freq"], out["zeta"], vib)


# ---------------------------------------------------------------------------------------------
# human interaction
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PostureResult:
    """Fig. 7 for one posture: the pressure and load-cell tracking FRFs and their two numbers."""

    frf_p: FrequencyResponse
    frf_o: FrequencyResponse
    p_o_low_freq_abs: float  # mean |T_o / T_sp| over 1-5 Hz
    max_abs_dev_from_clamped: float  # max | |T_p/T_sp| - clamped | over the plotted 1-100 Hz


@dataclass(frozen=True, eq=False)
class Postures:
    """Fig. 7: every posture's result, the target, and the clamped loop they are compared with."""

    postures: dict  # 1 | 2 | 3 -> PostureResult
    target: PlantModel
    clamped: FrequencyResponse  # the same loop on the clamped bench (fig. 5, with predictor)


def hand_on_load_cell_hz(params: TwinParams, posture: int) -> float:
    """Frequency (Hz) at which the handle and the hand's mass of ``posture`` resonate on the load
    cell's spring: the tip's own mode, which moves the loaded plant's resonance away from the
    clamped one the controller was designed for."""
    o = params.output
    return math.sqrt(o.load_cell_stiffness_n_m / (o.handle_mass_kg + POSTURES[posture].mass_kg)) / (2 * math.pi)


def postures(design_plant: PlantModel, cfg: Config, clamped_frf: FrequencyResponse, progress=None) -> Postures:
    """Fig. 7: closed loop, the user holds the handle still in three postures."""
    ctl = design_controller(design_plant)
    target = target_model(design_plant, W_T_HZ, ZETA_T)
    out = {}
    sp = excitation.chirp(0.0, 100.0, cfg.closed_loop_chirp_s, 0.5).value
    for k in (1, 2, 3):
        log = _run(cfg.bench(f"fig7/posture{k}"), ctl, sp, hand(k))
        fp = _frf(sp, log["T_p"], plot_grid())
        fo = _frf(sp, log["T_o"], plot_grid())
        low = (fp.freq_hz >= 1) & (fp.freq_hz <= 5)
        dev = float(np.max(np.abs(fp.magnitude - clamped_frf.magnitude))) if _same_grid([fp, clamped_frf]) else math.nan
        out[k] = PostureResult(fp, fo, float(np.mean(fo.magnitude[low])), dev)
        if progress:
            progress()
    return Postures(out, target, clamped_frf)


# ---------------------------------------------------------------------------------------------
# fig. 8 and fig. 9
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BackdriveRun:
    """Fig. 8, one loop: the imposed angle and the torque error over the kept cycles, and its bound."""

    angle_deg: np.ndarray
    error_nm: np.ndarray  # T_o - T_sp
    error_display_nm: np.ndarray  # low-passed at 20 Hz for the figure
    bound_nm: float  # max |T_o - T_sp|


BACKDRIVE_CASES = ((0.0, 0.25), (0.0, 0.5), (0.0, 1.0), (2.0, 0.25), (4.0, 0.25))


def backdrive(design_plant: PlantModel, cfg: Config, progress=None) -> dict:
    """Fig. 8: the user moves the link +/- 20 deg; torque error T_o - T_sp, open vs closed loop.
    Returns {(T_sp, f): {"open": BackdriveRun, "closed": BackdriveRun}}."""
    ctl = design_controller(design_plant)
    out = {}
    for tsp, f in BACKDRIVE_CASES:
        n = round((cfg.backdrive_cycles + 1) / f * FS_HZ)
        cond = imposed_motion(20.0, f)
        sp = np.full(n, tsp)
        keep = slice(round(FS_HZ / f), None)  # drop the first cycle
        res = {}
        for mode, c in (("open", None), ("closed", ctl)):
            log = _run(cfg.bench(f"fig8/Tsp{tsp:g}/f{f:g}/{mode}"), c, sp, cond)
            err = log["T_o"][keep] - tsp
            res[mode] = BackdriveRun(
                np.degrees(log["theta_o"][keep]),
                err,
                analysis.zero_phase_lowpass(err, FS_HZ, 20.0),
                float(np.max(np.abs(err))),
            )
        out[(tsp, f)] = res
        if progress:
            progress()
    return out


@dataclass(frozen=True, eq=False)
class SineRun:
    """Fig. 9, one loop: the load-cell torque and its fitted amplitude ratio and phase."""

    t_o: np.ndarray
    amplitude_ratio: float  # fitted amplitude of T_o / A over the window
    phase_deg: float


@dataclass(frozen=True, eq=False)
class SineCase:
    """Fig. 9, one setpoint: the desired torque, the fitted window, the open and the closed loop."""

    t_s: np.ndarray
    desired: np.ndarray
    window: tuple  # (start, stop) sample of the fitted and drawn window
    open: SineRun
    closed: SineRun


SINE_CASES = ((2.0, 0.5), (2.0, 3.0), (4.0, 0.5))


def sine_tracking(design_plant: PlantModel, cfg: Config, progress=None) -> dict:
    """Fig. 9: T_sp = A sin(2 pi f t) with the link held at 0 deg by the user."""
    ctl = design_controller(design_plant)
    out = {}
    n = int(cfg.hold_s * FS_HZ)
    t = np.arange(n) / FS_HZ
    for amp, f in SINE_CASES:
        sp = amp * np.sin(2 * np.pi * f * t)
        start = n - int((1.0 if f > 1 else 6.0) * FS_HZ)
        runs = {}
        for mode, c in (("open", None), ("closed", ctl)):
            # "the link is held in a fixed position by the user": a firm grip (posture 3)
            log = _run(cfg.bench(f"fig9/A{amp:g}/f{f:g}/{mode}"), c, sp, hand(3))
            a, ph, _ = analysis.sine_fit(t[start:], log["T_o"][start:], f)
            runs[mode] = SineRun(log["T_o"], a / amp, math.degrees(ph))
        out[(amp, f)] = SineCase(t, sp, (start, n), runs["open"], runs["closed"])
        if progress:
            progress()
    return out


def gains_table(fits: dict[int, FitResult]) -> list[dict]:
    """The gains of (7) for the paper's target, per hose length of ``fits`` (kb form and parallel form)."""
    rows = []
    for cm, fit in fits.items():
        kb = tune(fit.plant, W_T_HZ, ZETA_T)
        par = kb.to_parallel()
        rows.append(
            {
                "hose_cm": cm,
                "kb_p": kb.kb_p,
                "kb_i": kb.kb_i,
                "kb_d": kb.kb_d,
                "tf_s": kb.tf_s,
                "kp": par.kp,
                "ki": par.ki,
                "kd": par.kd,
            }
        )
    return rows
