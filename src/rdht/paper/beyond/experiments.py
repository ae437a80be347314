"""The runs beyond the paper, on the twin: the fastest target predicted from the open-loop
chirp against the twin's own stability onset, and the filtered Smith predictor against the
paper's design in the same runs (disturbance steps at the motor and at the link, setpoint
steps, backdriving, the postures of fig. 7).

Experiments only: the design math is :mod:`rdht.control.structures` and
:mod:`rdht.control.robust`; the closed loops run the generated controller kernel on the twin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rdht.control import analysis, robust, structures
from rdht.control import kernel as ctl_kernel
from rdht.control.controller import TorqueController
from rdht.control.tuning import target_model
from rdht.ident import excitation
from rdht.ident.fit import fit_sopdt
from rdht.ident.frf import estimate_frf
from rdht.model import constants as C
from rdht.model.plant import PlantModel
from rdht.twin import Bench, OutputCondition, clamped, hand, imposed_motion, physics

# the paper's target, which every structure here is designed for
ZETA_T = C.PAPER_TARGET_ZETA
W_T_HZ = C.PAPER_TARGET_FREQ_HZ
STRUCTURES = ("smith", "filtered_smith")
#: the onset rule on the twin: a target has lost stability when the settled command's RMS
#: above HF_CUT_HZ exceeds HF_FLOOR_NM (a quarter of the paper's +/-0.2 Nm torque-error band:
#: a vibration the user feels) after more than doubling from the previous target of the sweep
#: (growth, not the smooth rise of amplified sensor noise), or the command reaches the torque
#: limit, or is not finite
HF_CUT_HZ = 60.0
HF_JUMP = 2.0
HF_FLOOR_NM = 0.05
#: the targets of the twin's sweep (Hz), and the length (s) of every identification chirp
SWEEP_FREQS_HZ = np.arange(10.0, 90.1, 2.5)
CHIRP_S = 20.0
#: the backdrive runs' cycles kept after the first (dropped) one
BACKDRIVE_CYCLES = 2


# ---------------------------------------------------------------------------------------------
# the twin's loop with a disturbance added to the drive's command (the motor-side torque step)
# ---------------------------------------------------------------------------------------------


def _run_disturbed(p, x, ring, setpoint, motor_dist, theta_ref, ctl, log) -> np.ndarray:
    """The closed loop of :func:`rdht.twin.physics.run`, one tick at a time, with
    ``motor_dist[k]`` (Nm) added to the command on its way to the drive: a torque the controller
    does not know about. Per tick the sensors are sampled (:func:`physics.sense`), the controller
    kernel steps on the measured T_p, and one open-loop tick of :func:`physics.run` applies the
    disturbed command (it samples the same sensors again and advances the physics). Only the
    twin's public entry points are used, so this follows the twin as it changes. Returns the
    controller's commands."""
    dt = float(p[physics.P_DT])
    scratch = np.zeros(physics.N_CHANNELS)
    cmd = np.zeros(1)
    no_ctl = np.zeros(1)
    noise = np.zeros((1, 3))
    u_ctl = np.zeros(setpoint.size)
    for k in range(setpoint.size):
        physics.sense(p, x, theta_ref[k], (theta_ref[k + 1] - theta_ref[k]) / dt, noise[0], scratch)
        u_ctl[k] = ctl_kernel.step(ctl, setpoint[k], scratch[physics.C_TP])
        cmd[0] = u_ctl[k] + motor_dist[k]
        physics.run(p, x, ring, k, cmd, setpoint[k : k + 1], theta_ref[k : k + 2], noise, False, no_ctl, log[k : k + 1])
    return u_ctl


@dataclass(frozen=True)
class _Anchor(OutputCondition):
    """Clamped, with the clamp's anchor moved by ``step_rad`` (a 2 ms ramp from ``at_s``): a
    torque step k b^2 step_rad at the link, through the load cell."""

    step_rad: float = 0.0
    at_s: float = 0.0

    def reference(self, n_samples: int, dt: float) -> np.ndarray:
        """The anchor's position (rad) at each of ``n_samples + 1`` ticks of ``dt``: the step's ramp."""
        t = np.arange(n_samples + 1) * dt
        return self.step_rad * np.clip((t - self.at_s) / 2e-3, 0.0, 1.0)


def disturbance_run(
    bench: Bench, controller: TorqueController, n: int, at_s: float, motor_nm: float = 0.0, link_nm: float = 0.0
) -> dict:
    """Noise-free clamped closed loop at T_sp = 0 with a torque step at the motor (added to the
    drive command) or at the link (through the clamp) from ``at_s``; returns the channels."""
    params = bench.params
    base = clamped(params)
    # what holds the tip is the load cell's spring: moving its anchor by d pulls the link with
    # k b^2 d (Nm)
    k_lc = params.output.load_cell_stiffness_n_m
    b = params.output.lever_m
    cond = _Anchor(
        base.name, base.mass_kg, base.damping_n_s_m, base.stiffness_n_m, step_rad=-link_nm / (k_lc * b * b), at_s=at_s
    )
    p = physics.pack(params, cond.mass_kg, cond.damping_n_s_m, cond.stiffness_n_m, (1.0, 1.0), (0.0, 0.0))
    x, ring = physics.initial_state(p)
    ctl = controller.state.copy()
    ctl_kernel.prime(ctl, 0.0)
    t = np.arange(n) * bench.dt
    md = np.where(t >= at_s, motor_nm, 0.0)
    log = np.zeros((n, physics.N_CHANNELS))
    u = _run_disturbed(p, x, ring, np.zeros(n), md, cond.reference(n, bench.dt), ctl, log)
    out = {"t_s": t, **{name: log[:, i].copy() for i, name in enumerate(physics.CHANNELS)}}
    out["T_d"] = u  # the controller's command (the drive received T_d + the disturbance)
    return out


def _settle_after(t, e, at_s, band=0.02):
    """(peak |e| after ``at_s``, time from ``at_s`` to the last exit of +/- band x peak)."""
    m = t >= at_s
    tt, ee = t[m] - at_s, e[m] - e[m][0]
    peak = float(np.max(np.abs(ee)))
    out = np.nonzero(np.abs(ee) > band * peak)[0]
    if out.size == 0:
        return peak, 0.0
    if out[-1] == ee.size - 1:
        return peak, math.nan
    return peak, float(tt[out[-1] + 1])


# ---------------------------------------------------------------------------------------------
# identification from the twin's chirp and the certificate
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Identified:
    """The chirp's FRF (bands with averages), the fit (None when a model was given) and the
    certificate."""

    frf: object
    fit: object
    certificate: robust.Certificate


def identify_twin(
    bench: Bench, chirp_s: float = 20.0, model: PlantModel | None = None, f1_hz: float = 100.0
) -> Identified:
    """The user's chain on the twin: clamped chirp 0-f1_hz (the paper's 100 Hz), 0.5 Nm -> FRF with coherence ->
    sampled SOPDT fit -> robustness certificate of every structure, for the fitted model or
    for ``model`` (sampled convention) when given (e.g. the design model of the paper's runs;
    then no fit is made and ``fit`` is None)."""
    log = bench.chirp(0.0, f1_hz, chirp_s, 0.5, 0.0)
    fs = 1.0 / bench.dt
    frf = estimate_frf(log["T_d"], log["T_p"], fs, freq_hz=robust.coherent_grid(1.0, f1_hz, chirp_s), warn=False)
    fit = None
    if model is None:
        fit = fit_sopdt(estimate_frf(log["T_d"], log["T_p"], fs, warn=False), (1.0, 80.0), model="sampled")
        model, response = fit.plant, fit.model_response(frf.freq_hz)
    else:
        response = model.discretize(bench.dt).frequency_response(frf.freq_hz)
    cert = robust.certify(frf, response, model, ZETA_T, bench.dt, target_freq_hz=W_T_HZ)
    return Identified(frf=frf, fit=fit, certificate=cert)


@dataclass(frozen=True)
class TwinSweep:
    """w_t sweep of one structure on the twin: settled command's RMS above HF_CUT_HZ (Nm),
    peak |command| (Nm), and the onset by the module's rule (NaN when none in the sweep)."""

    structure: str
    freqs_hz: np.ndarray
    hf_rms_nm: np.ndarray
    peak_command_nm: np.ndarray
    onset_hz: float
    last_stable_hz: float


def _hf_rms(x: np.ndarray, dt: float, f_cut_hz: float = HF_CUT_HZ) -> float:
    x = x - np.mean(x)
    spec = np.fft.rfft(x)
    spec[np.fft.rfftfreq(x.size, dt) < f_cut_hz] = 0.0
    return float(np.sqrt(np.mean(np.fft.irfft(spec, x.size) ** 2)))


def twin_sweep(bench: Bench, model: PlantModel, structure: str, freqs_hz) -> TwinSweep:
    """Clamped 1 Nm steps at each w_t (xi_t = 0.707); the onset is the first w_t that breaks
    the rule (module constants), the sweep stops there."""
    hf, pk, done = [], [], []
    onset = math.nan
    sp = np.concatenate([np.zeros(100), np.ones(1400)])
    for wt in freqs_hz:
        try:
            ctl = TorqueController.design(model, float(wt), ZETA_T, structure=structure)
        except ValueError:  # the target cannot be designed at this sample rate
            onset = float(wt)
            break
        log = bench.run(clamped(bench.params), controller=ctl, setpoint=sp)
        u = log["T_d"]
        h = _hf_rms(u[700:], bench.dt) if np.all(np.isfinite(u)) else math.inf
        peak = float(np.max(np.abs(u)))
        hf.append(h)
        pk.append(peak)
        done.append(float(wt))
        jump = len(hf) > 1 and h > HF_JUMP * hf[-2] and h > HF_FLOOR_NM
        if not math.isfinite(h) or peak >= 0.99 * ctl.torque_limit or jump:
            onset = float(wt)
            break
    if math.isfinite(onset) and len(done) >= 2 and done[-1] == onset:
        last = done[-2]
    else:
        last = done[-1] if done else math.nan
    return TwinSweep(structure, np.asarray(done), np.asarray(hf), np.asarray(pk), onset, last)


# ---------------------------------------------------------------------------------------------
# the comparison runs
# ---------------------------------------------------------------------------------------------


def plant_mode_residual(t_s, y, model: PlantModel, at_s: float, window_s=(0.05, 0.3)) -> float:
    """RMS (Nm) of ``y`` band-passed to 0.7-1.3 x the model's frequency (zero-phase, 2nd-order
    Butterworth), from ``window_s[0]`` to ``window_s[1]`` after ``at_s``: what still rings at
    the plant's mode once the first transient has passed."""
    from scipy.signal import butter, sosfiltfilt

    dt = float(t_s[1] - t_s[0])
    sos = butter(2, [0.7 * model.freq_hz, 1.3 * model.freq_hz], btype="band", fs=1.0 / dt, output="sos")
    yb = sosfiltfilt(sos, np.asarray(y, float))
    w = (t_s >= at_s + window_s[0]) & (t_s < at_s + window_s[1])
    return float(np.sqrt(np.mean(yb[w] ** 2)))


def disturbance_comparison(bench: Bench, model: PlantModel, n: int = 800, at_s: float = 0.1) -> dict:
    """1 Nm steps at the motor and at the link, per structure: T_p error peak, settling, and the
    frequency and damping of the ringing (logarithmic decrement of its extrema), and what still
    rings at the plant's mode 50-300 ms after the step (:func:`plant_mode_residual`)."""
    out = {}
    for st in STRUCTURES:
        ctl = TorqueController.design(model, W_T_HZ, ZETA_T, structure=st)
        for where, kw in (("motor", {"motor_nm": 1.0}), ("link", {"link_nm": 1.0})):
            run = disturbance_run(bench, ctl, n, at_s, **kw)
            peak, settle = _settle_after(run["t_s"], run["T_p"], at_s)
            after = run["t_s"] >= at_s
            ring_hz, ring_zeta = analysis.ringing(
                run["t_s"][after], run["T_p"][after], float(np.mean(run["T_p"][-100:]))
            )
            out[(st, where)] = {
                "t_s": run["t_s"],
                "T_p": run["T_p"],
                "T_d": run["T_d"],
                "peak_nm": peak,
                "settling_s": settle,
                "ringing_hz": ring_hz,
                "ringing_zeta": ring_zeta,
                "plant_mode_residual_nm": plant_mode_residual(run["t_s"], run["T_p"], model, at_s),
            }
    return out


def backdrive_comparison(bench: Bench, model: PlantModel, freqs_hz=(0.25, 1.0), cycles: int = 2) -> dict:
    """The user moves the link +/- 20 deg (T_sp = 0): max |T_o - T_sp| after the first cycle."""
    out = {}
    for st in STRUCTURES:
        ctl = TorqueController.design(model, W_T_HZ, ZETA_T, structure=st)
        for f in freqs_hz:
            n = round((cycles + 1) / f / bench.dt)
            log = bench.run(imposed_motion(20.0, f), controller=ctl, setpoint=np.zeros(n))
            keep = slice(round(1.0 / f / bench.dt), None)
            out[(st, f)] = {
                "bound_nm": float(np.max(np.abs(log["T_o"][keep]))),
                "rms_nm": float(np.sqrt(np.mean(log["T_o"][keep] ** 2))),
            }
    return out


def posture_comparison(bench: Bench, model: PlantModel, chirp_s: float = 10.0) -> dict:
    """Fig. 7's chirp (0-100 Hz, 0.5 Nm) with the hand in each posture, per structure."""
    sp = excitation.chirp(0.0, 100.0, chirp_s, 0.5).value
    target = target_model(model, W_T_HZ, ZETA_T)
    grid = robust.coherent_grid(1.0, 100.0, chirp_s, 40)
    out = {}
    for st in STRUCTURES:
        ctl = TorqueController.design(model, W_T_HZ, ZETA_T, structure=st)
        for k in (1, 2, 3):
            log = bench.run(hand(k), controller=ctl, setpoint=sp)
            fp = estimate_frf(sp, log["T_p"], 1.0 / bench.dt, freq_hz=grid, warn=False)
            fo = estimate_frf(sp, log["T_o"], 1.0 / bench.dt, freq_hz=grid, warn=False)
            track = fp.freq_hz <= 15.0
            low = (fo.freq_hz >= 1.0) & (fo.freq_hz <= 5.0)
            ratio = np.abs(fp.response[track]) / np.abs(target.frequency_response(fp.freq_hz[track]))
            out[(st, k)] = {
                "frf_p": fp,
                "frf_o": fo,
                "tracking_max_rel_dev_to_15_hz": float(np.max(np.abs(ratio - 1))),
                "P_o_low_freq_abs": float(np.mean(np.abs(fo.response[low]))),
            }
    return out


def robustness_table(model: PlantModel) -> dict:
    """Per structure, on the design model (the `rdht tune` numbers): delay range and +/-10 %
    frequency robustness, the 1 Nm input-disturbance step's peak and 2 % settling, the least
    damping of that response's modes, and F's phase at 1, 10 and 20 Hz."""
    from rdht.control.tuning import tune_discrete

    pid = tune_discrete(model, W_T_HZ, ZETA_T, 1e-3)
    out = {}
    for st in STRUCTURES:
        x = structures.summarize(model, pid, st, search_s=model.delay_s + 30e-3)
        r = x.robustness
        z = np.exp(2j * np.pi * np.array([1.0, 10.0, 20.0]) * pid.dt_s)
        out[st] = {
            "delay_min_ms": r.delay_min_s * 1e3,
            "delay_max_ms": r.delay_max_s * 1e3,
            "stable_freq_minus_10": r.stable_freq_minus_10,
            "stable_freq_plus_10": r.stable_freq_plus_10,
            "disturbance_peak_nm": x.disturbance_peak,
            "disturbance_settling_ms": x.disturbance_settling_s * 1e3,
            "disturbance_least_damping": structures.disturbance_damping(pid, x.filter, model),
            "filter_phase_deg_1_10_20_hz": np.angle(structures.filter_transfer(x.filter, z), deg=True).tolist(),
        }
    return out


def setpoint_comparison(bench: Bench, model: PlantModel, n: int = 400) -> dict:
    """Noise-free clamped 1 Nm setpoint step per structure against G_t: overshoot and RMS."""
    target = target_model(model, W_T_HZ, ZETA_T)
    t = np.arange(n) * bench.dt
    tf = np.arange(0.0, t[-1], 1e-5)
    over_t = analysis.step_metrics(tf, target.step_response(tf)).overshoot_percent
    out = {"target_overshoot_percent": over_t}
    for st in STRUCTURES:
        ctl = TorqueController.design(model, W_T_HZ, ZETA_T, structure=st)
        log = bench.run(clamped(bench.params), controller=ctl, setpoint=np.concatenate([np.zeros(100), np.ones(n)]))
        y = log["T_p"][100:]
        out[st] = {
            "t_s": t,
            "T_p": y,
            "overshoot_percent": analysis.step_metrics(t, y).overshoot_percent,
            "rms_vs_target": float(np.sqrt(np.mean((y - target.step_response(t)) ** 2))),
        }
    return out


@dataclass(frozen=True)
class Runs:
    """Every run beyond the paper for one design model.

    Parameters
    ----------
    model : PlantModel
        The design model (sampled convention) both structures are designed from.
    certificate : rdht.control.robust.Certificate
        From the 0-100 Hz chirp (the paper's band).
    certificate_wide : rdht.control.robust.Certificate
        From a 0-200 Hz chirp, for the point estimate of the onset.
    sweeps : dict
        Structure -> :class:`TwinSweep`.
    disturbance : dict
        (structure, "motor" or "link") -> :func:`disturbance_comparison`'s entry.
    setpoint : dict
        :func:`setpoint_comparison`'s result.
    backdrive : dict
        (structure, frequency in Hz) -> :func:`backdrive_comparison`'s entry.
    postures : dict
        (structure, posture) -> :func:`posture_comparison`'s entry.
    robustness : dict
        Structure -> :func:`robustness_table`'s entry (on the design model).
    """

    model: PlantModel
    certificate: robust.Certificate
    certificate_wide: robust.Certificate
    sweeps: dict
    disturbance: dict
    setpoint: dict
    backdrive: dict
    postures: dict
    robustness: dict


def run_all(model: PlantModel, bench_for, progress=None) -> Runs:
    """Every run beyond the paper for the design ``model``, one protocol whether the paper's run
    is quick or not (so every verdict comes from the same runs).

    Parameters
    ----------
    model : PlantModel
        The design model, sampled convention.
    bench_for : callable
        ``bench_for(name, noise=True)`` gives the bench of the run ``name`` (its own noise
        stream).
    progress : callable, optional
        Called once per group of runs done.
    """

    def tick():
        if progress:
            progress()

    cert = identify_twin(bench_for("beyond: chirp"), CHIRP_S, model).certificate
    wide = identify_twin(bench_for("beyond: chirp to 200 Hz"), CHIRP_S, model, f1_hz=200.0).certificate
    tick()
    sweeps = {st: twin_sweep(bench_for(f"beyond: sweep {st}"), model, st, SWEEP_FREQS_HZ) for st in STRUCTURES}
    tick()
    quiet = bench_for("beyond: disturbance", noise=False)
    dist = disturbance_comparison(quiet, model)
    step = setpoint_comparison(quiet, model)
    tick()
    back = backdrive_comparison(bench_for("beyond: backdrive"), model, cycles=BACKDRIVE_CYCLES)
    post = posture_comparison(bench_for("beyond: postures"), model, 10.0)
    rob = robustness_table(model)
    tick()
    return Runs(model, cert, wide, sweeps, dist, step, back, post, rob)
