"""Checks of the twin against the paper's numbers and the physics behind them: static accuracy
and stiffness (sec. II), the delay budget of Table I (what the line's physics explains, what is
left to the software/command path), the human-interaction test (fig. 7), backdriving (fig. 8)
and a vibration metric for the w_t sweep (fig. 6).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import numpy as np

from rdht._validate import InputError
from rdht.ident import excitation
from rdht.ident.fit import fit_sopdt
from rdht.ident.frf import FrequencyResponse, estimate_frf, log_grid
from rdht.model.constants import MAX_TORQUE_NM, MEASURED_STIFFNESS_NM_PER_RAD, TABLE_I

from .bench import Bench, BenchLog, OutputCondition, clamped, hand, imposed_motion
from .linear import linear_model
from .params import TwinParams, paper_bench

# The calibration fits the static stiffness to the measured 230 Nm/rad with a 3 % residual
# weight (calibrate.py); the slow sweep of the check adds the friction's elastic regime and
# the pressure nonlinearity (about 1 %). 5 % holds both; the paper gives no uncertainty.
STIFFNESS_TOLERANCE = 0.05


@dataclass(frozen=True)
class StaticChecks:
    """The bench's static checks: the torque accuracy of a slow sweep and the transmission's stiffness."""

    accuracy_fraction_of_max: float  # max |T_p - T_o| / 20 Nm over a slow +/-15 Nm sweep
    stiffness_nm_per_rad: float  # slope of T_p over (theta_m - theta_o), |T| < 10 Nm
    measured_stiffness_nm_per_rad: float = MEASURED_STIFFNESS_NM_PER_RAD
    stiffness_tolerance: float = STIFFNESS_TOLERANCE

    @property
    def stiffness_rel_err(self) -> float:
        """The stiffness's relative error against the measured one."""
        return self.stiffness_nm_per_rad / self.measured_stiffness_nm_per_rad - 1.0

    @property
    def stiffness_ok(self) -> bool:
        """Whether the stiffness is within its tolerance of the measured one."""
        return abs(self.stiffness_rel_err) <= self.stiffness_tolerance


def static_checks(bench: Bench, amplitude_nm: float = 15.0, period_s: float = 20.0) -> StaticChecks:
    """Clamped, one slow sine of the command (quasi-static), both checks from the same run."""
    t = np.arange(int(period_s / bench.dt)) * bench.dt
    cmd = amplitude_nm * np.sin(2 * np.pi * t / period_s)
    log = bench.run(clamped(bench.params), commands=cmd)
    err = log["T_p"] - log["T_o"]
    m = np.abs(cmd) < 10.0
    k = np.polyfit((log["theta_m"] - log["theta_o"])[m], log["T_p_true"][m], 1)[0]
    return StaticChecks(
        accuracy_fraction_of_max=float(np.max(np.abs(err)) / MAX_TORQUE_NM), stiffness_nm_per_rad=float(k)
    )


# ---------------------------------------------------------------------------------------------
# Table I's delay: software/command path vs physics
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DelayBudget:
    """Where the twin's Table I delay (continuous convention, fit over 1-80 Hz) comes from, s.

    Each part is the change of the fitted delay when that element is added to the model, in
    this order: the distributed line alone (``line_s``: its wave propagation and higher modes,
    ideal drive, no losses), the drive's current loop (``drive_s``), the cylinders'
    Kelvin-Voigt losses (``loss_s``, a phase lead: negative), the 1 kHz zero-order hold
    (``hold_s``) and the explicit command-path delay (``explicit_s``). They add up to
    ``identified_s`` exactly. ``physical_s`` = line + drive + loss: what the bench's dynamics
    add. The explicit delay is the calibrated ``software_s`` + ``length_term_s`` (the part
    growing with the hose that no modelled physics produces); ``residual_s`` = explicit_s -
    (software_s + length_term_s) is the fit's non-additivity (the paper's criterion, the
    standard deviation of the complex error, removes its mean, so a pure delay added to a
    model is not added exactly to its fitted delay).
    """

    hose_length_m: float
    paper_s: float  # Table I (nan for a length the paper did not test)
    identified_s: float  # the twin's, from its linearised model with everything
    line_s: float
    drive_s: float
    loss_s: float
    physical_s: float
    hold_s: float
    explicit_s: float
    software_s: float  # calibrated constant command-path delay
    length_term_s: float  # calibrated delay growing with the hose length: unexplained by the physics
    residual_s: float
    wave_transit_s: float  # L / c, for reference: absorbed in the first mode, not a delay


# the fit scans delays >= 0; a part can be negative (a phase lead), so each part is fitted
# behind this known extra delay, which is then taken off again
_PROBE_DELAY_S = 2e-3


def _fitted_delay(model, freq_hz, delay=True, hold=True) -> float:
    h = model.frequency_response(freq_hz, delay=delay, hold=hold) * np.exp(-2j * np.pi * freq_hz * _PROBE_DELAY_S)
    frf = FrequencyResponse(freq_hz, h, np.ones_like(freq_hz), np.ones(freq_hz.size, dtype=int))
    return fit_sopdt(frf, (1.0, 80.0), model="continuous").plant.delay_s - _PROBE_DELAY_S


# a pure function of frozen inputs with a frozen result: a run and its tests ask for the same ones
@functools.lru_cache(maxsize=16)
def delay_budget(hose_m: float, params: TwinParams | None = None) -> DelayBudget:
    """Split the twin's identified delay for a hose of ``hose_m`` metres (see DelayBudget)."""
    base = (params or paper_bench()).with_hose(hose_m)
    t, m = base.transmission, base.motor
    f = np.arange(1.0, 80.0 + 1e-9, 0.1)
    lossless = replace(
        base, transmission=replace(t, output_side_loss_s=0.0, input_side_loss_s=0.0, hose_wall_loss_s=0.0)
    )
    ideal = replace(lossless, motor=replace(m, current_loop_time_constant_s=1e-7))
    full = linear_model(base)
    line = _fitted_delay(linear_model(ideal), f, delay=False, hold=False)
    with_drive = _fitted_delay(linear_model(lossless), f, delay=False, hold=False)
    dynamics = _fitted_delay(full, f, delay=False, hold=False)
    with_hold = _fitted_delay(full, f, delay=False, hold=True)
    identified = _fitted_delay(full, f)
    software, length_term = t.delay_constant_s, t.delay_per_metre_s_m * t.hose_length_m
    cm = round(hose_m * 100)
    paper = TABLE_I[cm][2] * 1e-3 if cm in TABLE_I and abs(cm / 100 - hose_m) < 1e-9 else math.nan
    return DelayBudget(
        hose_length_m=float(hose_m),
        paper_s=paper,
        identified_s=identified,
        line_s=line,
        drive_s=with_drive - line,
        loss_s=dynamics - with_drive,
        physical_s=dynamics,
        hold_s=with_hold - dynamics,
        explicit_s=identified - with_hold,
        software_s=software,
        length_term_s=length_term,
        residual_s=identified - with_hold - (software + length_term),
        wave_transit_s=t.hose_length_m / t.wave_speed_m_s,
    )


# ---------------------------------------------------------------------------------------------
# vibration (fig. 6: "30 Hz stays stable but vibrates")
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Vibration:
    """Oscillation of a channel above the closed loop's band, in its own unit (Nm)."""

    rms: float  # RMS of the channel's content in the band
    peak_hz: float  # frequency of the largest spectral line in the band
    peak_amplitude: float  # amplitude of that line (sine amplitude, Hann-window corrected)
    band_hz: tuple


def vibration_index(log: BenchLog, channel: str = "T_o", band_hz=(40.0, 250.0), skip_s: float = 0.2) -> Vibration:
    """How much ``channel`` of ``log`` oscillates in ``band_hz`` once ``skip_s`` has passed:
    a hold or a step response of the closed loop; what a reader would call vibration is the
    RMS and the dominant line of the load-cell torque (or of the command, channel "T_d") above
    the closed loop's bandwidth. Sensor noise sets a floor (compare with the same run at a
    lower w_t)."""
    lo, hi = (float(b) for b in band_hz)
    if not (0 <= lo < hi):
        raise InputError(f"band_hz must be (low, high) with 0 <= low < high, got {band_hz!r}")
    dt = float(log.t_s[1] - log.t_s[0]) if log.t_s.size > 1 else 1e-3
    y = np.asarray(log[channel], dtype=float)[int(round(skip_s / dt)) :]
    if y.size < 64:
        raise InputError(f"the log needs at least 64 samples after skip_s={skip_s} s, got {y.size}")
    y = y - np.mean(y)
    f = np.fft.rfftfreq(y.size, dt)
    band = (f >= lo) & (f <= hi)
    spec = np.fft.rfft(y)
    rms = math.sqrt(2.0 * np.sum(np.abs(spec[band]) ** 2)) / y.size
    w = np.hanning(y.size)
    amp = 2.0 * np.abs(np.fft.rfft(y * w)) / np.sum(w)
    i = int(np.argmax(np.where(band, amp, 0.0)))
    return Vibration(rms=float(rms), peak_hz=float(f[i]), peak_amplitude=float(amp[i]), band_hz=(lo, hi))


def hold_vibration(
    bench: Bench,
    controller,
    level_nm: float = 1.0,
    duration_s: float = 2.0,
    channel: str = "T_o",
    band_hz=(40.0, 250.0),
) -> Vibration:
    """:func:`vibration_index` of a clamped closed-loop hold at ``level_nm`` (after a step)."""
    n = int(round(duration_s / bench.dt))
    log = bench.run(clamped(bench.params), controller=controller, setpoint=np.full(n, level_nm))
    return vibration_index(log, channel, band_hz)


# ---------------------------------------------------------------------------------------------
# human interaction (fig. 7) and backdriving (fig. 8)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class InteractionResponse:
    """Closed-loop chirp responses with the user holding the handle, against the clamped ones."""

    condition: str
    frf_p: FrequencyResponse  # T_sp -> T_p
    frf_o: FrequencyResponse  # T_sp -> T_o
    clamped_p: FrequencyResponse  # T_sp -> T_p, clamped (the design condition)
    max_rel_dev_p: float  # max | |T_p/T_sp| / |clamped| - 1 | over the band
    peak_p: float  # max |T_p/T_sp| around the resonance (RESONANCE_BAND_HZ)
    peak_p_hz: float
    notch_p: float  # min |T_p/T_sp| around the resonance
    notch_p_hz: float
    ratio_min: float  # min and max of |T_p/T_sp| / |clamped| around the resonance
    ratio_max: float
    low_freq_o: float  # mean |T_o/T_sp| over 1-5 Hz
    band_hz: tuple


# where the plant's resonance (25-40 Hz) and a shifted copy of it can show in the closed loop
RESONANCE_BAND_HZ = (20.0, 50.0)


def hand_interaction(
    bench: Bench, controller, conditions=None, band_hz=(1.0, 100.0), duration_s: float = 20.0, amplitude_nm: float = 0.5
) -> dict:
    """Fig. 7 on the twin: a 0-100 Hz chirp setpoint of ``amplitude_nm`` with the user holding
    the handle (default: the three postures), compared over ``band_hz`` with the clamped run."""
    conditions = conditions if conditions is not None else {k: hand(k) for k in (1, 2, 3)}
    sp = excitation.chirp(0.0, 100.0, duration_s, amplitude_nm).value
    lo, hi = band_hz
    grid = log_grid(max(lo, 1.0), hi, 40)
    fs = 1.0 / bench.dt

    def frf(log, ch):
        """The FRF from the setpoint to channel ``ch`` of ``log`` on the check's grid."""
        return estimate_frf(sp, log[ch], fs, freq_hz=grid, warn=False)

    ref = frf(bench.run(clamped(bench.params), controller=controller, setpoint=sp), "T_p")
    out = {}
    for key, cond in conditions.items():
        log = bench.run(cond, controller=controller, setpoint=sp)
        fp, fo = frf(log, "T_p"), frf(log, "T_o")
        mag, mref = np.abs(fp.response), np.abs(ref.response)
        inb = (fp.freq_hz >= lo) & (fp.freq_hz <= hi)
        res = (fp.freq_hz >= RESONANCE_BAND_HZ[0]) & (fp.freq_hz <= RESONANCE_BAND_HZ[1])
        ip = int(np.argmax(np.where(res, mag, -np.inf)))
        inotch = int(np.argmin(np.where(res, mag, np.inf)))
        ratio = mag / mref
        low = (fo.freq_hz >= 1.0) & (fo.freq_hz <= 5.0)
        out[key] = InteractionResponse(
            cond.name,
            fp,
            fo,
            ref,
            float(np.max(np.abs(ratio[inb] - 1.0))),
            float(mag[ip]),
            float(fp.freq_hz[ip]),
            float(mag[inotch]),
            float(fp.freq_hz[inotch]),
            float(np.min(ratio[res])),
            float(np.max(ratio[res])),
            float(np.mean(np.abs(fo.response[low]))),
            (lo, hi),
        )
    return out


@dataclass(frozen=True)
class Backdrive:
    """The user moves the link +/- amplitude at freq_hz with a constant setpoint."""

    setpoint_nm: float
    freq_hz: float
    open_bound_nm: float  # max |T_o - T_sp|, open loop (T_d = T_sp)
    closed_bound_nm: float  # same, closed loop
    angle_deg: np.ndarray
    open_error_nm: np.ndarray
    closed_error_nm: np.ndarray

    @property
    def ratio(self) -> float:
        """Open-loop over closed-loop bound: how much the loop reduces the backdrive torque."""
        return self.open_bound_nm / self.closed_bound_nm


def backdrive(
    bench: Bench,
    controller,
    setpoint_nm: float = 0.0,
    freq_hz: float = 0.25,
    amplitude_deg: float = 20.0,
    cycles: int = 2,
    condition: OutputCondition | None = None,
) -> Backdrive:
    """Fig. 8 on the twin: torque error at the load cell while the link is moved; the first
    cycle is dropped (start-up)."""
    cond = condition or imposed_motion(amplitude_deg, freq_hz)
    n = int(round((cycles + 1) / freq_hz / bench.dt))
    keep = slice(int(round(1.0 / freq_hz / bench.dt)), None)
    sp = np.full(n, float(setpoint_nm))
    lo = bench.run(cond, commands=sp)
    lc = bench.run(cond, controller=controller, setpoint=sp)
    eo, ec = lo["T_o"][keep] - setpoint_nm, lc["T_o"][keep] - setpoint_nm
    return Backdrive(
        float(setpoint_nm),
        float(freq_hz),
        float(np.max(np.abs(eo))),
        float(np.max(np.abs(ec))),
        np.degrees(lc["theta_o"][keep]),
        eo,
        ec,
    )
