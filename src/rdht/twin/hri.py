"""The twin's side of the interaction analysis: the output side's parameters for
:mod:`rdht.control.interaction`, the port chirp (``rdht bench hri-chirp``: the output moved
through a stiff grip while the controller holds its setpoint) and the growth rate of the
coupled motion with an arm, which the model's stability verdict is checked against.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
from scipy.signal import hilbert

from rdht import _validate
from rdht._validate import InputError
from rdht.control.interaction import OutputSide
from rdht.ident import excitation

from .bench import Bench, BenchLog, OutputCondition, hand
from .human import POSTURES, JointArm
from .params import TwinParams

# the hri-chirp log: what a bench with an output encoder records
LOG_UNITS = {"t": "s", "setpoint": "Nm", "T_d": "Nm", "T_p": "Nm", "T_o": "Nm", "theta_o": "rad"}


def dahl_describing_function(f_c_nm: float, break_away_rad: float, amplitude_rad: float) -> tuple[float, float]:
    """The fundamental of the twin's Dahl friction under a sinusoidal motion of amplitude A:
    (in-phase part over A, the equivalent stiffness in Nm/rad; quadrature part in Nm, the
    equivalent damping times the velocity amplitude).

    In the steady cycle the friction on the rising half is F_c - (F_c + F_t) exp(-(theta + A) /
    theta_c) with F_t = F_c tanh(A / theta_c) its value at the turning points, the falling half
    its mirror image; the two Fourier coefficients are integrated over the rising half. For
    A >> theta_c it is Coulomb's (0, 4 F_c / pi); for A << theta_c the elastic F_c / theta_c with
    no dissipation.
    """
    f_c = _validate.non_negative("f_c_nm", f_c_nm)
    th_c = _validate.positive("break_away_rad", break_away_rad)
    a = _validate._float("amplitude_rad", amplitude_rad)
    if not a > 0:
        raise InputError(f"amplitude_rad must be > 0 (inf: Coulomb's limit), got {a!r}")
    if math.isinf(a) or f_c == 0.0:
        return 0.0, 4.0 * f_c / math.pi
    # the transition after a turning point spans ~sqrt(2 theta_c / A) of phase: resolve it
    n = int(min(2_000_001, max(4001, 400 * math.sqrt(a / th_c)))) | 1
    phi = np.linspace(-0.5 * math.pi, 0.5 * math.pi, n)
    theta = a * np.sin(phi)
    f_top = f_c * math.tanh(a / th_c)
    f = f_c - (f_c + f_top) * np.exp(-(theta + a) / th_c)
    w = np.full(n, 2.0)
    w[1:-1:2], w[0], w[-1] = 4.0, 1.0, 1.0  # Simpson
    h = phi[1] - phi[0]
    in_phase = 2.0 / math.pi * h / 3.0 * float(np.sum(w * f * np.sin(phi)))
    quadrature = 2.0 / math.pi * h / 3.0 * float(np.sum(w * f * np.cos(phi)))
    return in_phase / a, quadrature


def output_side(
    params: TwinParams, velocity_amplitude_rad_s: float = math.inf, angle_amplitude_rad: float = math.inf
) -> OutputSide:
    """The twin's joint as the interaction model sees it.

    The motor side is everything before the sensing point (the distal pressure sensors) as one
    inertia: rotor, pulley and both lines' fluid reflected to the pulley, 2 rho L (A_e r)^2 / A_h
    (below the line's own modes the column moves as a whole); its damping to ground is the
    motor's viscous friction and the lines' flow resistance reflected the same way,
    2 (A_e r)^2 R_hose. The transmission's stiffness and loss are then what the plant's pole
    pair asks (:class:`rdht.control.interaction.JointModel`): the mode's damping that is not
    the motor side's is the cylinders', belts' and hose's material loss, which strains only
    with the transmission.

    The friction on either side of the sensing point enters in motion as its viscous part plus
    the describing function of its Dahl model (:func:`dahl_describing_function`) at the angle
    amplitude A and velocity amplitude V of the motion, the same on both sides (at an arm's
    mode the motor side follows the link): a spring to ground and a damper (quadrature / V).
    A = inf is Coulomb's limit (a damper 4 F_c / (pi V)); V = inf (default) keeps the viscous
    parts alone, the least damping the friction gives. The load cell and the handle are the
    interface to the hand.
    """
    v = _validate._float("velocity_amplitude_rad_s", velocity_amplitude_rad_s)
    if not v > 0:
        raise InputError(f"velocity_amplitude_rad_s must be > 0 (inf: viscous only), got {v!r}")
    a = _validate._float("angle_amplitude_rad", angle_amplitude_rad)
    if not a > 0:
        raise InputError(f"angle_amplitude_rad must be > 0 (inf: Coulomb's limit), got {a!r}")
    t, o, m = params.transmission, params.output, params.motor
    b2 = o.lever_m**2

    def friction(f_c, break_away):
        if math.isinf(v):
            return 0.0, 0.0
        k, q = dahl_describing_function(f_c, break_away, a)
        return q / v, k

    out_d, out_k = friction(
        t.output_coulomb_friction_nm + o.bearing_coulomb_friction_nm, t.output_friction_break_away_rad
    )
    mot_d, mot_k = friction(m.coulomb_friction_nm + t.input_coulomb_friction_nm, m.friction_break_away_rad)
    return OutputSide(
        stiffness_nm_per_rad=None,
        link_inertia_kgm2=o.link_inertia_kg_m2,
        damping_nms_per_rad=t.output_viscous_friction_nm_s_rad,
        interface_stiffness_nm_per_rad=o.load_cell_stiffness_n_m * b2,
        interface_damping_nms_per_rad=o.load_cell_damping_n_s_m * b2,
        handle_inertia_kgm2=o.handle_mass_kg * b2,
        motor_inertia_kgm2=params.motor_side_inertia_kg_m2 + t.fluid_inertia_kg_m2,
        motor_damping_nms_per_rad=m.viscous_friction_nm_s_rad + 2.0 * t.torque_per_pa_m3**2 * t.hose_resistance_pa_s_m3,
        friction_damping_nms_per_rad=out_d,
        friction_stiffness_nm_per_rad=out_k,
        motor_friction_damping_nms_per_rad=mot_d,
        motor_friction_stiffness_nm_per_rad=mot_k,
    )


@dataclass(frozen=True)
class _MovedOutput(OutputCondition):
    """A stiff grip that moves the tip along a given angle trajectory (one sample per tick
    edge)."""

    trajectory_rad: np.ndarray = None

    def reference(self, n_samples: int, dt: float) -> np.ndarray:
        """The grip's angle at the ``n_samples + 1`` tick edges (rad)."""
        return self.trajectory_rad[: n_samples + 1]


def port_chirp_trajectory(
    f0_hz: float,
    f1_hz: float,
    duration_s: float,
    velocity_amplitude_rad_s: float,
    fs_hz: float,
    max_angle_rad: float = 0.05,
) -> np.ndarray:
    """A logarithmic sweep of the output angle with a constant velocity amplitude (the angle
    capped at ``max_angle_rad`` at the low end), one sample per tick edge."""
    f0_hz = _validate.positive("f0_hz", f0_hz)
    f1_hz = _validate.positive("f1_hz", f1_hz)
    if not f0_hz < f1_hz < fs_hz / 2:
        raise InputError(f"the port chirp needs 0 < f0 < f1 < Nyquist ({fs_hz / 2:g} Hz), got {f0_hz:g}, {f1_hz:g}")
    duration_s = _validate.positive("duration_s", duration_s)
    v = _validate.positive("velocity_amplitude_rad_s", velocity_amplitude_rad_s)
    n = int(round(duration_s * fs_hz))
    if n > excitation.MAX_SAMPLES:
        raise InputError(f"the port chirp would have {n} samples, more than {excitation.MAX_SAMPLES}")
    t = np.arange(n + 1) / fs_hz
    rate = math.log(f1_hz / f0_hz) / duration_s
    phase = 2 * math.pi * f0_hz * (np.exp(rate * t) - 1.0) / rate
    f_inst = f0_hz * np.exp(rate * t)
    amp = np.minimum(v / (2 * math.pi * f_inst), max_angle_rad)
    return amp * np.sin(phase)


def hri_chirp(
    bench: Bench,
    controller,
    f0_hz: float = 1.0,
    f1_hz: float = 150.0,
    duration_s: float = 20.0,
    velocity_amplitude_rad_s: float = 0.3,
    setpoint_nm: float = 0.0,
) -> BenchLog:
    """The port experiment: the controller holds ``setpoint_nm`` while a stiff grip moves the
    output along :func:`port_chirp_trajectory`; the log has the output encoder's angle
    (``theta_o_enc``, quantized like the motor's) beside the bench's channels.

    Parameters
    ----------
    bench : Bench
    controller : TorqueController or a software-in-the-loop controller (as ``Bench.run``)
    f0_hz, f1_hz : float
        Sweep band, Hz (0 < f0 < f1 < Nyquist).
    duration_s : float
        Sweep length, s.
    velocity_amplitude_rad_s : float
        Output velocity amplitude, rad/s (the angle capped at 0.05 rad at the low end).
    setpoint_nm : float
        Torque setpoint held, Nm.
    """
    sp = _validate.finite("setpoint_nm", setpoint_nm)
    fs = 1.0 / bench.dt
    traj = port_chirp_trajectory(f0_hz, f1_hz, duration_s, velocity_amplitude_rad_s, fs)
    grip = POSTURES["moving"]
    cond = _MovedOutput(
        "output moved by a port chirp", grip.mass_kg, grip.damping_n_s_m, grip.stiffness_n_m, trajectory_rad=traj
    )
    n = traj.size - 1
    log = bench.run(cond, controller=controller, setpoint=np.full(n, sp))
    q = 2 * math.pi / 2**bench.params.sensors.encoder_bits
    log.channels["theta_o_enc"] = q * np.floor(log["theta_o"] / q + 0.5)
    log.channels["setpoint"] = np.full(n, sp)
    return log


def write_hri_log(log: BenchLog, path: str | os.PathLike) -> None:
    """The port chirp's log CSV (columns and units: :data:`LOG_UNITS`, sidecar beside it)."""
    cols = {"t": log.t_s, "setpoint": log["setpoint"], "T_d": log["T_d"], "T_p": log["T_p"], "T_o": log["T_o"]}
    cols["theta_o"] = log["theta_o_enc"]
    excitation.write_columns(path, cols, units=LOG_UNITS)


# ---------------------------------------------------------------------------------------------
# the coupled motion with an arm: its growth rate on the twin
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ArmRun:
    """One kicked run with an arm: the envelope's growth rate (1/s, > 0 growing) of the output
    angle over the fit window, the mean velocity amplitude there (rad/s), the largest command
    (Nm) and the mean angle amplitude over the fit window (rad)."""

    growth_rate_per_s: float
    velocity_amplitude_rad_s: float
    peak_command_nm: float
    angle_amplitude_rad: float


KICK_NM, KICK_S, FIT_S = 8.0, 0.05, (0.15, 1.4)


def kicked_run(bench: Bench, controller, arm: JointArm, duration_s: float = 1.5) -> ArmRun:
    """The arm on the output, the controller holding 0 Nm after a setpoint pulse of
    :data:`KICK_NM` for :data:`KICK_S` (large enough that the friction's describing function is
    small beside the arm's damping); the growth rate is the slope of the log of
    the output angle's Hilbert envelope over :data:`FIT_S`."""
    dt = bench.dt
    n = int(round(duration_s / dt))
    sp = np.zeros(n)
    sp[int(0.02 / dt) : int((0.02 + KICK_S) / dt)] = KICK_NM
    log = bench.run(hand(arm, bench.params), controller=controller, setpoint=sp)
    t = log.t_s
    m = (t > FIT_S[0]) & (t < FIT_S[1])
    x = log["theta_o"] - np.mean(log["theta_o"][m])
    env = np.abs(hilbert(x))
    venv = np.abs(hilbert(np.gradient(x, dt)))
    slope = np.polyfit(t[m], np.log(env[m] + 1e-15), 1)[0]
    return ArmRun(float(slope), float(np.mean(venv[m])), float(np.max(np.abs(log["T_d"]))), float(np.mean(env[m])))


@dataclass(frozen=True)
class CheckPoint:
    """One (stiffness, damping) point of the twin check: the model's verdict and growth rate
    (ln of the largest pole radius / dt) beside the twin's, and the run's amplitudes."""

    stiffness_nm_per_rad: float
    damping_nms_per_rad: float
    inertia_kgm2: float
    predicted_stable: bool
    model_growth_per_s: float
    twin_stable: bool
    twin_growth_per_s: float
    velocity_amplitude_rad_s: float
    angle_amplitude_rad: float = math.inf


@dataclass(frozen=True)
class Onset:
    """The arm stiffness where the coupled loop turns unstable at one damping, model and twin
    (Nm/rad; NaN when not crossed in the searched range)."""

    damping_nms_per_rad: float
    model_nm_per_rad: float
    twin_nm_per_rad: float

    @property
    def relative_difference(self) -> float:
        """|twin - model| / model."""
        return abs(self.twin_nm_per_rad - self.model_nm_per_rad) / self.model_nm_per_rad


@dataclass(frozen=True)
class TwinCheck:
    """The check's points and onsets, the amplitudes of its runs (median over them) and the
    output side the model used at those."""

    points: tuple
    onsets: tuple
    velocity_amplitude_rad_s: float
    output: OutputSide
    angle_amplitude_rad: float = math.inf

    def near_onset(self, p: CheckPoint, band: float = 0.1) -> bool:
        """Whether ``p`` lies within ``band`` (relative) of the model's onset stiffness at its
        damping: there the onset's tolerance, not the verdict, is what is checked."""
        for o in self.onsets:
            if o.damping_nms_per_rad == p.damping_nms_per_rad and math.isfinite(o.model_nm_per_rad):
                return abs(p.stiffness_nm_per_rad - o.model_nm_per_rad) <= band * o.model_nm_per_rad
        return False


def _bisect(fn, lo, hi, n):
    """The crossing of fn (True above it) in [lo, hi] by ``n`` halvings (NaN if not bracketed)."""
    if fn(lo) or not fn(hi):
        return math.nan
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        if fn(mid):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def check_arms(
    bench: Bench,
    controller,
    plant,
    stiffnesses_nm_per_rad,
    dampings_nms_per_rad,
    inertia_kgm2: float,
    onset_range_nm_per_rad=None,
    halvings: int = 6,
) -> TwinCheck:
    """The model's coupled-stability verdict against the twin's kicked runs
    (:func:`kicked_run`) at every (stiffness, damping) of the grid, and, per damping, the onset
    stiffness found both ways. The model's output side is the twin's with the friction's
    describing function at the amplitudes of the twin's motion it is compared with (at a point,
    that run's; at an onset, the mean of the two runs of the twin's bisection nearest its
    onset, the motion at the onset).

    Parameters
    ----------
    bench : Bench
        Best noise-free (the growth rate of a kicked run is then deterministic).
    controller : TorqueController
    plant : PlantModel
        The SOPDT plant of the model (sampled convention).
    stiffnesses_nm_per_rad, dampings_nms_per_rad : sequence of float
        The grid (within the documented human ranges: the twin's arm refuses others).
    inertia_kgm2 : float
        The arm's inertia.
    onset_range_nm_per_rad : (float, float), optional
        Where the twin's onset is bisected (default the grid's stiffness span); the model's is
        searched over half its low end to twice its high end.
    halvings : int
        Bisection steps on the twin (6: 1.6 % of the range).
    """
    from rdht.control.interaction import JointModel

    ks = [float(k) for k in stiffnesses_nm_per_rad]
    bs = [float(b) for b in dampings_nms_per_rad]

    def radius(k, b, v, a):
        model = JointModel(plant, output_side(bench.params, v, a))
        return float(model.coupled_poles(controller, (np.array([k]), np.array([b]), np.array([inertia_kgm2])))[0])

    runs = {(k, b): kicked_run(bench, controller, JointArm(k, b, inertia_kgm2)) for k in ks for b in bs}
    points = []
    for (k, b), run in runs.items():
        r = radius(k, b, run.velocity_amplitude_rad_s, run.angle_amplitude_rad)
        points.append(
            CheckPoint(
                k,
                b,
                inertia_kgm2,
                r < 1.0,
                math.log(r) / controller.dt,
                run.growth_rate_per_s < 0.0,
                run.growth_rate_per_s,
                run.velocity_amplitude_rad_s,
                run.angle_amplitude_rad,
            )
        )
    v_all = float(np.median([r.velocity_amplitude_rad_s for r in runs.values()]))
    a_all = float(np.median([r.angle_amplitude_rad for r in runs.values()]))
    lo, hi = onset_range_nm_per_rad or (min(ks), max(ks))
    onsets = []
    for b in bs:
        seen = []

        def twin_unstable(k, b=b, seen=seen):
            run = kicked_run(bench, controller, JointArm(k, b, inertia_kgm2))
            seen.append((run.velocity_amplitude_rad_s, run.angle_amplitude_rad))
            return run.growth_rate_per_s >= 0.0

        kt = _bisect(twin_unstable, lo, hi, halvings)
        v, a = np.mean(seen[-2:], axis=0) if seen else (v_all, a_all)
        # the model's onset searched beyond the grid (the model takes any arm)
        km = _bisect(lambda k, b=b, v=v, a=a: radius(k, b, v, a) >= 1.0, 0.5 * lo, 2.0 * hi, 30)
        onsets.append(Onset(b, km, kt if lo <= km <= hi else math.nan))
    return TwinCheck(tuple(points), tuple(onsets), v_all, output_side(bench.params, v_all, a_all), a_all)
