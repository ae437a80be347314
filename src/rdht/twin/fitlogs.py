"""Calibration of the twin to a user's bench logs: the physical parameters that make the twin
give the same logs.

Each log is one test, named by a prefix ``KIND:PATH`` (a plain path is a chirp):

- ``chirp``: the clamped open-loop identification chirp (columns ``t, T_d, T_p``, and ``T_o``
  when logged), at any amplitude and bias; compared as frequency responses T_d -> T_p (and
  T_d -> T_o) on a log grid, so the amplitude and bias dependence (friction) is seen per log;
- ``static``: clamped, a slow large command (columns ``t, T_d, T_p, T_o, theta_m``); compared in
  time (the motor angle per torque is the static stiffness, the gap between T_p and T_o the
  output-side friction); its slow signals also give the sensors' noise (second differences);
- ``backdrive``: the output moved by hand, the motor off or commanded (columns ``t, T_d, T_o,
  theta_o``: the link angle, rad, from an encoder on the output), moved by something much
  stiffer than the load cell (a hand holding firmly, a second motor); compared in time (the
  friction and inertia the mover feels).

The twin replays each log's own command (and, for a backdrive test, its measured link angle)
noise-free, and :func:`scipy.optimize.least_squares` fits the parameters of :data:`FITTED`
within their physical ranges (:data:`rdht.twin.params.RANGES`). Standard errors come from the
Jacobian of the scaled residuals at the optimum (covariance s^2 (J^T J)^-1, s^2 the residual
variance). The fit starts twice: from the prior, and from a fit of the chirps alone (when there
are chirps and other logs), and keeps the better optimum: along the trade-off of the current
loop's lag against the command delay the misfit has more than one minimum, and a fit from the
prior can stop in a false one (noise-free chirps and static test of the bench of
studies/twin_calibration.py: a lag of 0.028 ms for the true 0.2 ms, at 14 times the misfit of
the true parameters). A parameter that the logs do not determine (its standard error exceeds
:data:`UNDETERMINED_RELATIVE_SE` of its value, its column of J is zero, or the two fits reach the
same misfit :data:`SPLIT_SE` standard errors apart: the Jacobian at one minimum does not see the
other) is put back to its prior and the fit repeated without it; it is named with a note, never
given a made-up value.
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares

from rdht._validate import InputError
from rdht.ident.frf import estimate_frf, log_grid
from rdht.ident.io import read_log

from .bench import Bench, OutputCondition, clamped
from .params import RANGES, TwinParams, paper_bench

KINDS = ("chirp", "static", "backdrive")
COLUMNS = {
    "chirp": ("T_d", "T_p"),
    "static": ("T_d", "T_p", "T_o", "theta_m"),
    "backdrive": ("T_d", "T_o", "theta_o"),
}
OPTIONAL = {"chirp": ("T_o",), "static": ("p_A", "p_B"), "backdrive": ("T_p",)}
BAR_PA = 1e5  # a bench log's pressures are in bar (rdht.ident.excitation.KNOWN_UNITS)

# the parameters fitted, and which tests can tell them (a parameter none of the given tests
# informs is not fitted: it is named undetermined)
FITTED = {
    "transmission.input_coulomb_friction_nm": ("chirp", "static", "backdrive"),
    "transmission.output_coulomb_friction_nm": ("static", "backdrive", "chirp"),
    "transmission.output_viscous_friction_nm_s_rad": ("backdrive",),
    "transmission.effective_bulk_modulus_pa": ("chirp",),
    "transmission.hose_friction_factor": ("chirp",),
    "transmission.output_side_loss_s": ("chirp",),
    "transmission.input_side_loss_s": ("chirp",),
    "transmission.input_side_stiffness_n_m": ("chirp", "static"),
    "transmission.output_side_stiffness_n_m": ("chirp", "static"),
    "motor.current_loop_time_constant_s": ("chirp",),
    "transmission.delay_constant_s": ("chirp",),
}
# estimated from the logs directly (second differences of slow signals), not by the fit
NOISE = ("sensors.pressure_noise_pa", "sensors.load_cell_noise_n")
# parameters the twin adds together or that one hose length cannot separate: never fitted
NOT_SEPARABLE = {
    "motor.coulomb_friction_nm": "adds to transmission.input_coulomb_friction_nm in the twin (both act "
    "before the sensor); the fit moves the sum through the transmission's share",
    "output.bearing_coulomb_friction_nm": "adds to transmission.output_coulomb_friction_nm (both after "
    "the sensor); the fit moves the sum through the transmission's share",
    "transmission.delay_per_metre_s_m": "logs of one hose length give the total delay only; the fit "
    "moves its constant part",
}
UNDETERMINED_RELATIVE_SE = 0.5  # a standard error above half the value: the data do not tell it
# two fits (one from the prior, one from a fit of the chirps alone) whose sums of squares differ by
# at most this many residual variances fit the logs equally well (a 3-sigma difference for one
# degree of freedom); a parameter they place more than SPLIT_SE standard errors apart is not
# singled out by the logs
SPLIT_CHI2 = 9.0
SPLIT_SE = 3.0
# residual units: an FRF point's relative error, and a torque in time (Nm), that count as one
FRF_UNIT = 0.02  # 2 %: the spread of repeated chirps on a bench
TORQUE_UNIT_NM = 0.01  # 10 mNm: ~ the load cell's and the pressure torque's noise per sample
# a time-domain test is compared after its start (the start's transients) and before its end
# (where the smoothed measured path of a backdrive test has its filter's edge)
SKIP_S = 1.0
SKIP_END_S = 0.25
FRF_BAND_HZ = (2.0, 80.0)  # the band the paper fits (1-80 Hz), above the chirp's first second


# converged: a step moves the (Jacobian-scaled) parameters by less than 0.1 %, or the cost by
# less than 0.1 %
XTOL = FTOL = 1e-3


class CalibrationError(InputError):
    """The calibration could not be done (bad logs) or did not converge: one sentence."""


@dataclass(frozen=True)
class TestLog:
    """One bench log and the test it is (``kind``); columns in SI (pressures in Pa)."""

    kind: str
    path: str
    columns: dict
    dt: float

    @property
    def n(self) -> int:
        """Samples in the log."""
        return next(iter(self.columns.values())).size


def parse_log_argument(text: str) -> tuple[str, str]:
    """``KIND:PATH`` or ``PATH`` (a chirp) -> (kind, path)."""
    kind, sep, rest = str(text).partition(":")
    if sep and kind in KINDS:
        return kind, rest
    return "chirp", str(text)


def read_test_log(kind: str, path: str | os.PathLike) -> TestLog:
    """Read a log of test ``kind`` (see the module docstring for the columns)."""
    if kind not in KINDS:
        raise CalibrationError(f"log kind must be one of {', '.join(KINDS)}, got {kind!r}")
    path = os.fspath(path)
    log = read_log(path, list(COLUMNS[kind]))
    cols = dict(log.columns)
    for name in OPTIONAL[kind]:
        try:
            cols[name] = read_log(path, [name]).columns[name]
        except InputError:  # an optional column that is not there (or not usable)
            continue
        if name in ("p_A", "p_B"):
            cols[name] = cols[name] * BAR_PA
    return TestLog(kind, path, cols, 1.0 / log.fs_hz)


def _power_share(x: np.ndarray, dt: float, lo_hz: float, hi_hz: float) -> float:
    """Share of the (mean-removed) power of ``x`` between ``lo_hz`` and ``hi_hz``."""
    spec = np.abs(np.fft.rfft(np.asarray(x, dtype=float) - np.mean(x))) ** 2
    f = np.fft.rfftfreq(np.size(x), dt)
    total = float(np.sum(spec))
    return float(np.sum(spec[(f >= lo_hz) & (f <= hi_hz)])) / total if total > 0 else 0.0


STATIC_MAX_HZ = 2.0  # a static test's command: nearly all its power below this
MIN_BACKDRIVE_DEG = 2.0  # a backdrive test moves the link at least this much (peak to peak)


def check_test(log: TestLog) -> None:
    """Refuse a log that is not the test its kind says (a chirp called static gives nonsense)."""
    cmd = log.columns["T_d"]
    if log.kind == "chirp":
        share = _power_share(cmd, log.dt, *FRF_BAND_HZ)
        if share < 0.3:
            raise CalibrationError(
                f"{log.path}: a chirp log's command must sweep {FRF_BAND_HZ[0]:g}-{FRF_BAND_HZ[1]:g} Hz; only "
                f"{100 * share:.0f} % of its power lies there"
            )
    elif log.kind == "static":
        fast = 1.0 - _power_share(cmd, log.dt, 0.0, STATIC_MAX_HZ)
        if fast > 0.05:
            raise CalibrationError(
                f"{log.path}: a static log's command must be slow; {100 * fast:.0f} % of its power lies above "
                f"{STATIC_MAX_HZ:g} Hz"
            )
    else:
        span = math.degrees(float(np.ptp(log.columns["theta_o"])))
        if span < MIN_BACKDRIVE_DEG:
            raise CalibrationError(
                f"{log.path}: a backdrive log's link must move; theta_o spans {span:.2g} deg, at least "
                f"{MIN_BACKDRIVE_DEG:g} are needed"
            )


# --- parameters <-> vector ---------------------------------------------------------------------
def get(params: TwinParams, name: str) -> float:
    """The value of one parameter of ``params`` by its dotted name (``group.field`` or a top-level field)."""
    group, _, f = name.partition(".")
    return float(getattr(getattr(params, group), f)) if f else float(getattr(params, group))


def with_values(params: TwinParams, values: dict) -> TwinParams:
    """``params`` with the "group.field" ``values`` replaced."""
    groups: dict = {}
    for name, v in values.items():
        group, _, f = name.partition(".")
        groups.setdefault(group, {})[f] = float(v)
    return replace(params, **{g: replace(getattr(params, g), **d) for g, d in groups.items()})


# --- the twin replaying a log ------------------------------------------------------------------
@dataclass(frozen=True)
class _ImposedPath(OutputCondition):
    """The link's tip moved along a measured angle (rad per sample) by something far stiffer
    than the load cell (pinned, with a moving anchor)."""

    path_rad: np.ndarray = field(default_factory=lambda: np.zeros(1))

    def reference(self, n_samples: int, dt: float) -> np.ndarray:
        """The tip's path (rad) at the ``n_samples + 1`` tick edges, continued at its last rate past its end."""
        p = np.asarray(self.path_rad, dtype=float)[: n_samples + 1]
        if p.size < n_samples + 1:  # a measured path ends at the last sample: on at its last rate
            rate = p[-1] - p[-2] if p.size > 1 else 0.0
            p = np.concatenate([p, p[-1] + rate * np.arange(1, n_samples + 2 - p.size)])
        return p


REPLAY_BITS = 48


def replay(params: TwinParams, log: TestLog) -> dict:
    """The noise-free twin's channels for ``log``'s test, from rest at its first command."""
    # ideal sensors without quantisation: the fit's finite differences must not see the steps
    fine = replace(params.sensors, pressure_bits=REPLAY_BITS, load_cell_bits=REPLAY_BITS, encoder_bits=REPLAY_BITS)
    bench = Bench(replace(params, sensors=fine), noise=False)
    cmd = np.asarray(log.columns["T_d"], dtype=float)
    if log.kind == "backdrive":
        cond = _ImposedPath(
            "imposed (measured)", math.inf, 0.0, 0.0, path_rad=smooth_path(log.columns["theta_o"], log.dt)
        )
    else:
        cond = clamped(params)
    return bench.run(cond, commands=cmd).channels


PATH_CUTOFF_HZ = 20.0  # a hand's motion lies far below; the link's ringing on the load cell far above


def smooth_path(theta_rad: np.ndarray, dt: float) -> np.ndarray:
    """The measured link angle without its encoder steps and the link's ringing on the load
    cell (zero-phase low-pass at :data:`PATH_CUTOFF_HZ`): the motion that was imposed."""
    from scipy.signal import butter, sosfiltfilt

    sos = butter(2, PATH_CUTOFF_HZ * 2.0 * dt, output="sos")
    return sosfiltfilt(sos, np.asarray(theta_rad, dtype=float))


def _grid() -> np.ndarray:
    return log_grid(*FRF_BAND_HZ, points_per_decade=20)


def _frf(u, y, dt):
    return estimate_frf(u, y, 1.0 / dt, freq_hz=_grid(), warn=False).response


def _decimate(x: np.ndarray, step: int) -> np.ndarray:
    return x[::step]


class _Measured:
    """What each log is compared by, computed once from the measured columns."""

    def __init__(self, log: TestLog) -> None:
        self.log = log
        c = log.columns
        if log.kind == "chirp":
            self.outputs = [k for k in ("T_p", "T_o") if k in c]
            self.frf = {k: _frf(c["T_d"], c[k], log.dt) for k in self.outputs}
        else:
            self.outputs = [k for k in ("T_p", "T_o") if k in c]
            if log.kind == "static":
                self.outputs.append("theta_m")
            self.step = max(1, log.n // 400)
            self.start = int(round(SKIP_S / log.dt))
            self.stop = log.n - int(round(SKIP_END_S / log.dt))

    def residual(self, sim: dict, stiffness_nm_rad: float) -> np.ndarray:
        """This log's misfit against the twin's replay ``sim``, each part scaled by its noise or tolerance."""
        c, dt = self.log.columns, self.log.dt
        r = []
        if self.log.kind == "chirp":
            for k in self.outputs:
                hm = self.frf[k]
                hs = _frf(c["T_d"], sim[k], dt)
                e = (hs - hm) / np.maximum(np.abs(hm), 1e-3 * np.max(np.abs(hm)))
                r += [e.real / FRF_UNIT, e.imag / FRF_UNIT]
        else:
            for k in self.outputs:
                # theta_m in torque units through the prior's static stiffness; each channel's own
                # offset (sensor zero, encoder reference) is not a parameter of the twin
                scale = stiffness_nm_rad if k == "theta_m" else 1.0
                w = slice(self.start, self.stop)
                d = _decimate((sim[k][w] - c[k][w]) * scale, self.step)
                r.append((d - d.mean()) / TORQUE_UNIT_NM)
        return np.concatenate(r)


# --- noise from slow signals -------------------------------------------------------------------
def _second_difference_sigma(x: np.ndarray, blocks: int = 10) -> tuple[float, float]:
    """White-noise standard deviation of ``x`` from its second differences (std sqrt(6) sigma
    for white noise; a slow signal adds almost nothing), and its standard error from ``blocks``
    blocks."""
    d2 = np.diff(np.asarray(x, dtype=float), 2) / math.sqrt(6.0)
    parts = np.array_split(d2, blocks)
    sig = np.array([np.std(p) for p in parts])
    return float(np.std(d2)), float(np.std(sig, ddof=1) / math.sqrt(blocks))


def estimate_noise(logs, params: TwinParams) -> tuple[dict, dict]:
    """(estimates {name: (value, se)}, notes {name: why not}) of the sensors' noise."""
    est, notes = {}, {}
    slow = [lg for lg in logs if lg.kind == "static"] or [lg for lg in logs if lg.kind == "backdrive"]
    if not slow:
        for n in NOISE:
            notes[n] = "needs a static (or backdrive) log: a chirp's fast signal hides the noise"
        return est, notes
    lg = slow[0]
    aer = params.transmission.torque_per_pa_m3
    if "p_A" in lg.columns:
        est["sensors.pressure_noise_pa"] = _second_difference_sigma(lg.columns["p_A"])
    elif "T_p" in lg.columns:
        # T_p = A_e r (p_A - p_B): two independent sensors' noise
        s, se = _second_difference_sigma(lg.columns["T_p"])
        est["sensors.pressure_noise_pa"] = (s / (aer * math.sqrt(2.0)), se / (aer * math.sqrt(2.0)))
    else:
        notes["sensors.pressure_noise_pa"] = f"{lg.path} has neither p_A nor T_p"
    if "T_o" in lg.columns:
        b = params.output.lever_m
        s, se = _second_difference_sigma(lg.columns["T_o"])
        est["sensors.load_cell_noise_n"] = (s / b, se / b)
    else:
        notes["sensors.load_cell_noise_n"] = f"{lg.path} has no T_o"
    return est, notes


# --- the fit -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Calibration:
    """The calibrated twin and what the logs told about each parameter.

    Attributes
    ----------
    params : TwinParams
        The prior with the determined parameters replaced.
    estimates : dict
        "group.field" -> (value, standard error) for each determined parameter (SI).
    undetermined : dict
        "group.field" -> why it was left at its prior.
    prior : dict
        "group.field" -> the prior value of every parameter named above.
    rms : dict
        log path -> RMS of its scaled residuals at the optimum (1: within the residual units).
    nfev : int
        Replays of the logs the fit took (its Jacobians' included).
    elapsed_s : float
        Wall time of the calibration, s.
    """

    params: TwinParams
    estimates: dict
    undetermined: dict
    prior: dict
    rms: dict
    nfev: int
    elapsed_s: float

    def record(self) -> dict:
        """The ``calibration`` object of a twin file."""
        return {
            "method": "rdht twin calibrate: least squares on the logs' FRFs and time series",
            "estimates": {
                k: {"value": v, "standard_error": se, "prior": self.prior[k]} for k, (v, se) in self.estimates.items()
            },
            "undetermined": {k: {"prior": self.prior[k], "note": note} for k, note in self.undetermined.items()},
            "rms_scaled_residual": self.rms,
            "simulations": self.nfev,
        }


def _bounds(name: str, prior: float) -> tuple[float, float]:
    lo, hi, _ = RANGES[name]
    return lo / prior, hi / prior


def _fit(logs, meas, prior: TwinParams, names: list[str], max_steps: int, start: TwinParams | None = None):
    """Trust-region least squares on z = value / prior, inside the physical ranges, from the
    values of ``start`` (default: the prior)."""
    x0 = np.array([get(prior, n) for n in names])
    lo = np.array([_bounds(n, v)[0] for n, v in zip(names, x0, strict=True)])
    hi = np.array([_bounds(n, v)[1] for n, v in zip(names, x0, strict=True)])
    z_start = np.ones_like(x0) if start is None else np.array([get(start, n) for n in names]) / x0
    z_start = np.clip(z_start, lo, hi)
    k0 = prior.transmission.static_stiffness_nm_per_rad
    count = [0]

    def residual(z):
        """All logs' misfits for the scaled parameter vector ``z`` (the logs replayed in parallel)."""
        count[0] += 1
        p = with_values(prior, dict(zip(names, z * x0, strict=True)))
        # the twin's loop releases the GIL: the logs replay side by side on the machine's cores
        sims = list(pool.map(lambda lg: replay(p, lg), logs))
        return np.concatenate([m.residual(s, k0) for s, m in zip(sims, meas, strict=True)])

    with ThreadPoolExecutor(max_workers=min(len(logs), os.cpu_count() or 1)) as pool:
        sol = least_squares(
            residual,
            z_start,
            bounds=(lo, hi),
            x_scale="jac",
            diff_step=1e-3,
            max_nfev=max_steps,
            xtol=XTOL,
            ftol=FTOL,
        )
    return sol, x0, count[0]


def _chirps_fit(logs, meas, prior: TwinParams, names: list[str], max_steps: int):
    """The second start of the whole fit: the parameters the chirps inform, fitted to the chirps
    alone. Returns (the prior with those values, or None when there is no second start: no chirps,
    only chirps, or a chirps' fit that did not converge; the replays the fit took)."""
    chirps = [i for i, lg in enumerate(logs) if lg.kind == "chirp"]
    sub = [n for n in names if "chirp" in FITTED[n]]
    if not chirps or len(chirps) == len(logs) or not sub:
        return None, 0
    sol, x0, used = _fit([logs[i] for i in chirps], [meas[i] for i in chirps], prior, sub, max_steps)
    if not (sol.status > 0 and np.all(np.isfinite(sol.fun))):
        return None, used  # a start from the prior again would repeat the first fit
    return with_values(prior, dict(zip(sub, sol.x * x0, strict=True))), used


def _split_by_fits(fits, best, s2: float, x0: np.ndarray, se: np.ndarray) -> dict:
    """{index: the other fit's value} of the parameters that two fits of the same misfit place
    further apart than :data:`SPLIT_SE` standard errors: the logs do not single them out (the
    Jacobian's standard error, taken at one minimum, does not see the other). Fits whose misfits
    differ by more than :data:`SPLIT_CHI2` residual variances are not the same misfit: the worse
    one stopped in a minimum the better one shows to be false."""
    out = {}
    for other in fits:
        if other is best or 2.0 * (other.cost - best.cost) > SPLIT_CHI2 * s2:
            continue
        for i, (a, b) in enumerate(zip(best.x * x0, other.x * x0, strict=True)):
            if abs(a - b) > SPLIT_SE * se[i]:
                out[i] = float(b)
    return out


def calibrate(logs, prior: TwinParams | None = None, max_steps: int = 100) -> Calibration:
    """Fit the twin's parameters to ``logs`` (:class:`TestLog`; see the module docstring).

    Parameters
    ----------
    logs : sequence of TestLog
    prior : TwinParams, optional
        Starting values and the values kept for what the logs do not determine (default: the
        paper's bench). Its hose length is the logs' bench's.
    max_steps : int
        Most trial points per fit (scipy's ``max_nfev``: each costs one replay of the logs, and
        its Jacobian one per parameter); reaching it is non-convergence.

    Raises
    ------
    CalibrationError
        No logs, a log sampled at another rate than the twin, or a fit that does not converge.
    """
    t0 = time.perf_counter()
    prior = prior or paper_bench()
    logs = list(logs)
    if not logs:
        raise CalibrationError("calibration needs at least one log")
    for lg in logs:
        if abs(lg.dt - prior.sample_period_s) > 1e-6 * prior.sample_period_s:
            raise CalibrationError(
                f"{lg.path}: sampled every {lg.dt:g} s, the twin every {prior.sample_period_s:g} s; log at the twin's rate"
            )
        if lg.n * lg.dt < SKIP_S + SKIP_END_S + 1.0:
            raise CalibrationError(
                f"{lg.path}: {lg.n * lg.dt:g} s long; a test log needs at least {SKIP_S + SKIP_END_S + 1.0:g} s"
            )
    for lg in logs:
        check_test(lg)
    kinds = {lg.kind for lg in logs}
    names = [n for n, by in FITTED.items() if kinds & set(by)]
    undetermined = {n: f"needs a {' or '.join(by)} log" for n, by in FITTED.items() if n not in names}
    undetermined.update(NOT_SEPARABLE)
    meas = [_Measured(lg) for lg in logs]
    nfev = 0
    while True:
        second, used = _chirps_fit(logs, meas, prior, names, max_steps)
        nfev += used
        fits = []
        for start in [None] if second is None else [None, second]:  # None: from the prior
            sol, x0, used = _fit(logs, meas, prior, names, max_steps, start)
            nfev += used
            if not (sol.status > 0 and np.all(np.isfinite(sol.fun))):
                raise CalibrationError(
                    f"the calibration did not converge in {max_steps} steps ({sol.message}); nothing was written"
                )
            fits.append(sol)
        # the better of the fits; the other tells whether the logs single out its values
        sol = min(fits, key=lambda f: f.cost)
        dof = max(1, sol.fun.size - len(names))
        s2 = float(sol.fun @ sol.fun) / dof
        values = sol.x * x0
        # covariance of z = value / prior (a well-scaled problem), then in SI units
        jz = sol.jac
        try:
            cov_z = s2 * np.linalg.inv(jz.T @ jz)
        except np.linalg.LinAlgError:
            cov_z = np.full((len(names), len(names)), np.inf)
        se = np.sqrt(np.abs(np.diag(cov_z))) * np.abs(x0)
        zero_col = np.linalg.norm(jz, axis=0) == 0.0
        bad = [
            i
            for i in range(len(names))
            if zero_col[i] or not np.isfinite(se[i]) or se[i] > UNDETERMINED_RELATIVE_SE * abs(values[i])
        ]
        split = {} if bad else _split_by_fits(fits, sol, s2, x0, se)
        if not bad and not split:
            break
        for i in bad:
            undetermined[names[i]] = (
                "the logs do not move the twin's response with it"
                if zero_col[i]
                else f"the logs leave it uncertain (standard error {se[i]:.3g} for a value of {values[i]:.3g})"
            )
        for i, other in split.items():
            undetermined[names[i]] = (
                f"two fits of the same misfit put it at {values[i]:.4g} and {other:.4g}, "
                f"{abs(values[i] - other) / se[i]:.0f} standard errors apart: the logs do not single it out"
            )
        bad = sorted({*bad, *split})
        names = [n for i, n in enumerate(names) if i not in bad]
        if not names:
            sol = None
            break
    estimates = {}
    params = prior
    if names and sol is not None:
        estimates = {n: (float(v), float(e)) for n, v, e in zip(names, values, se, strict=True)}
        params = with_values(prior, {n: v for n, (v, _) in estimates.items()})
    noise_est, noise_notes = estimate_noise(logs, params)
    for n, (v, e) in noise_est.items():
        lo, hi, _ = RANGES[n]
        if lo <= v <= hi:
            estimates[n] = (v, e)
        else:
            noise_notes[n] = f"the estimate {v:.3g} lies outside its physical range"
    undetermined.update(noise_notes)
    params = with_values(params, {n: v for n, (v, _) in noise_est.items() if n in estimates})
    # the fitted residuals per log (with the final parameters)
    k0 = prior.transmission.static_stiffness_nm_per_rad
    rms = {}
    for lg, m in zip(logs, meas, strict=True):
        r = m.residual(replay(params, lg), k0)
        rms[lg.path] = float(np.sqrt(np.mean(r**2)))
    every = list(estimates) + list(undetermined)
    prior_values = {n: get(prior, n) for n in every}
    return Calibration(params, estimates, undetermined, prior_values, rms, nfev, time.perf_counter() - t0)


# --- the tests, run on a twin (for studies and tests of the method) -----------------------------
CHIRP_CASES = ((0.35, 0.0), (0.75, 0.0), (0.5, 1.0))  # (amplitude, bias), Nm


def run_tests(
    params: TwinParams, seed: int = 0, duration_s: float = 20.0, chirps=CHIRP_CASES, noise: bool = True
) -> list[TestLog]:
    """The calibration's tests run on a twin of ``params``: one clamped chirp 0-100 Hz per
    (amplitude, bias) of ``chirps``, a static test (a +/-15 Nm sine over ``duration_s``) and a
    backdrive test (the link moved +/-20 deg at 1 Hz, motor commanded 0); each with its own
    sensor noise stream from ``seed``."""
    from rdht.ident.excitation import chirp

    root = np.random.SeedSequence(seed)
    streams = iter(root.spawn(len(chirps) + 2))
    dt = params.sample_period_s
    out = []
    for amp, bias in chirps:
        ex = chirp(0.0, 100.0, duration_s, amp, bias=bias, fs_hz=1.0 / dt)
        log = Bench(params, seed=next(streams), noise=noise).run(clamped(params), commands=ex.value)
        out.append(TestLog("chirp", f"chirp A{amp:g} bias{bias:g}", _channels(log, COLUMNS["chirp"] + ("T_o",)), dt))
    t = np.arange(int(round(duration_s / dt))) * dt
    cmd = 15.0 * np.sin(2 * np.pi * t / duration_s)
    log = Bench(params, seed=next(streams), noise=noise).run(clamped(params), commands=cmd)
    out.append(TestLog("static", "static", _channels(log, COLUMNS["static"] + ("p_A", "p_B")), dt))
    # the mover starts gently (a 1 s raised-cosine fade-in), as a hand does
    fade = np.minimum(1.0, np.arange(t.size + 1) * dt)
    path = math.radians(20.0) * np.sin(2 * np.pi * np.arange(t.size + 1) * dt) * 0.5 * (1 - np.cos(np.pi * fade))
    moved = _ImposedPath("moved +/-20 deg at 1 Hz", math.inf, 0.0, 0.0, path_rad=path)
    log = Bench(params, seed=next(streams), noise=noise).run(moved, commands=np.zeros(t.size))
    out.append(TestLog("backdrive", "backdrive", _channels(log, COLUMNS["backdrive"] + ("T_p",)), dt))
    return out


def _channels(log, names) -> dict:
    return {k: np.asarray(log[k], dtype=float) for k in names}


def write_test_log(log: TestLog, path: str | os.PathLike) -> None:
    """Write ``log`` as a CSV a bench would (pressures in bar; t first)."""
    from rdht.ident.excitation import write_columns

    units = {"t": "s", "T_d": "Nm", "T_p": "Nm", "T_o": "Nm", "p_A": "bar", "p_B": "bar"}
    units.update(theta_m="rad", theta_o="rad")
    cols = {"t": np.arange(log.n) * log.dt}
    cols.update({k: v * (1e-5 if k in ("p_A", "p_B") else 1.0) for k, v in log.columns.items()})
    write_columns(path, cols, units={k: units[k] for k in cols})
