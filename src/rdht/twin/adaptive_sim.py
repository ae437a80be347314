"""The adaptive predictor against the twin's scenarios, as fast as the compiled closed loop
allows: the loop of :meth:`rdht.twin.bench.Bench.run` (the controller's kernel inside the
physics' loop) run in blocks of one estimation hop, the parameters following the scenario's
segments, the estimate and the certified update between two blocks (what the runner does
beside its 1 ms path, here synchronously and reproducibly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rdht._validate import InputError
from rdht.control.adaptive import Adaptation, AdaptiveController, AdaptSettings, dither

from . import physics
from .scenarios import Scenario, SegmentedRun


@dataclass(frozen=True)
class ScenarioRun:
    """One closed-loop run on a scenario. Per sample: ``t_s``, the setpoint the controller was
    given ``r`` (with the dither), the command ``u``, the measured T_p ``tp``, the twin's true
    T_p ``tp_true``, and ``tp_sensed``: the measured T_p less the sensors' random noise (what
    the pressure sensors, with their calibration errors, report of the torque the plant
    makes); ``rows`` the adaptation log (empty for a fixed design), ``summary`` its stats
    (None when fixed)."""

    t_s: np.ndarray
    r: np.ndarray
    u: np.ndarray
    tp: np.ndarray
    tp_true: np.ndarray
    tp_sensed: np.ndarray
    rows: tuple
    summary: dict | None
    dither_nm: float


def run_scenario(
    scenario: Scenario,
    controller,
    setpoint,
    *,
    seed: int = 0,
    adapt: AdaptSettings | None = None,
    dither_nm: float = 0.0,
    noise: bool = True,
    settle_s: float = 1.0,
) -> ScenarioRun:
    """Run ``controller`` (a :class:`~rdht.control.controller.TorqueController`, certified,
    structure "smith") on ``scenario`` with ``setpoint`` (Nm per sample; its length is the run's).

    ``adapt`` None: the fixed design. Otherwise the adaptive predictor with these settings; its
    dither (``adapt.dither_nm``) is added to the setpoint. ``dither_nm`` adds the same dither to
    a fixed design's setpoint (a like-for-like comparison). Sensor errors and noise are seeded
    by ``seed`` as :class:`~rdht.twin.bench.Bench` seeds them.
    """
    sp = np.ascontiguousarray(setpoint, dtype=float)
    n = sp.size
    if n < 1 or not np.all(np.isfinite(sp)):
        raise InputError("the setpoint must be a non-empty finite sequence")
    dt = scenario.base_params.sample_period_s
    extra = adapt.max_extra_delay_s if adapt is not None else 0.0
    ctl = AdaptiveController(controller, controller.model.delay_s + extra)
    if abs(ctl.dt - dt) > 1e-15:
        raise InputError(f"the controller runs at dt={ctl.dt}, the twin at {dt}")
    rms = adapt.dither_nm if adapt is not None else float(dither_nm)
    r = sp + np.resize(dither(rms, dt) if rms > 0 else np.zeros(1), n)
    bench = SegmentedRun(scenario, seed, noise, settle_s, float(r[0]))
    ctl.prime(float(r[0]))
    z = bench.noise(n)
    adaptation = Adaptation(ctl, adapt) if adapt is not None else None
    log = np.zeros(0)
    cuts, at_cut = (), None
    if adaptation is not None:
        cuts = range(adaptation.window, n, adaptation.hop)

        def at_cut(k: int) -> None:
            w = slice(k - adaptation.window, k)
            coeffs = adaptation.update(k * dt, r[w], log[w, physics.C_TD], log[w, physics.C_TP])
            if coeffs is not None:
                adaptation.install(coeffs)

    log = bench.log_buffer(n)
    bench.run(np.zeros(n), r, z, ctl.state, cuts, at_cut, log=log)
    aer = bench.packs[0][physics.P.aer]
    tp = log[:, physics.C_TP].copy()
    return ScenarioRun(
        t_s=np.arange(n) * dt,
        r=r,
        u=log[:, physics.C_TD].copy(),
        tp=tp,
        tp_true=log[:, physics.C_TP_TRUE].copy(),
        tp_sensed=tp - aer * (z[:, 0] - z[:, 1]),
        rows=tuple(adaptation.rows) if adaptation is not None else (),
        summary=adaptation.summary(delay_includes_link=False) if adaptation is not None else None,
        dither_nm=rms,
    )


def ordinary_setpoint(duration_s: float, dt_s: float, seed: int = 0, level_nm: float = 2.0, hold_s=(0.3, 0.8)):
    """ "Ordinary setpoint activity": steps to random levels within +/- ``level_nm`` (Nm), each
    held for a random time in ``hold_s`` (s), smoothed by a 10 ms moving average (a user's
    commands, not a test signal)."""
    rng = np.random.default_rng(seed)
    n = round(duration_s / dt_s)
    out = np.empty(n)
    k = 0
    while k < n:
        m = round(rng.uniform(*hold_s) / dt_s)
        out[k : k + m] = rng.uniform(-level_nm, level_nm)
        k += m
    w = max(1, round(0.01 / dt_s))
    return np.convolve(np.concatenate([np.full(w - 1, out[0]), out]), np.ones(w) / w, mode="valid")


#: the torque signals :func:`tracking_error_rms` can judge, as :class:`ScenarioRun` fields
TRACKING_SIGNALS = {"measured": "tp", "sensed": "tp_sensed", "true": "tp_true"}


def tracking_error_rms(
    run: ScenarioRun,
    target_freq_hz: float,
    target_zeta: float,
    delay_s: float,
    t0_s: float,
    signal: str = "measured",
) -> float:
    """RMS (Nm) of T_p - G_t r from ``t0_s`` on: G_t the target loop (2nd order at the target,
    unit gain) with the plant's delay ``delay_s``, sampled exactly as the loop is.

    ``signal`` says which T_p: "measured" (default), what the controller regulates, with the
    sensors' random noise (a floor no controller removes); "sensed", the same less that noise
    (the torque the plant makes as the calibrated sensors report it: the tracking error the
    controller is responsible for); "true", the twin's true torque (it adds the sensors'
    seeded calibration errors, which no controller sees)."""
    from rdht.model.plant import PlantModel

    if signal not in TRACKING_SIGNALS:
        raise InputError(f"signal must be one of {', '.join(TRACKING_SIGNALS)}, got {signal!r}")
    dt = float(run.t_s[1] - run.t_s[0])
    g = PlantModel(target_freq_hz, target_zeta, delay_s).discretize(dt)
    # from the first setpoint's steady state (the run starts settled there)
    yref = g.simulate(run.r - run.r[0]) + run.r[0]
    k0 = round(t0_s / dt)
    e = getattr(run, TRACKING_SIGNALS[signal])[k0:] - yref[k0:]
    return float(math.sqrt(np.mean(e * e)))
