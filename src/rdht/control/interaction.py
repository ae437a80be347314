"""The interaction port of the torque-controlled joint: what a person holding the output feels
with the sampled controller running, whether that port is passive, for which human arms the
coupled system is stable, and the Z-width of a virtual spring-damper rendered on top.

The joint, linear: a motor-side inertia J_m with damping d to ground drives the output link
J_o (damping b_o, the friction after the sensing point as equivalent viscous damping) through
the transmission, a stiffness k with a parallel loss c; T_p = k (theta_m - theta_o) is the
measured torque and the motor torque is the held command, delayed by tau (exact, fractional).
The output held as in the identification (rigidly, or on the interface, e.g. the load cell, to
ground) has the identified plant's poles: with the output side's stiffness that fixes J_m and d
(and c = 0), with its motor side (J_m, d from the parts) it fixes k and c, so the SOPDT plant of
(2) and the output side fix the model (:class:`JointModel`). The friction's describing-function
parts (springs and dampers to ground) act in motion only. The port is the link: its angle
theta_o against the torque the environment applies to it (-T_o on the bench, whose load cell
reads the link pushing on what holds it).

A sampled controller makes the port periodically time-varying: a velocity at w excites torques
at every alias w + k w_s. Its harmonic transfer function is diag(Z_c(j w_k)) + p g^T (Z_c the
continuous part, p the held command's path to the port torque, g the sampled measurement's
dependence on the motion, through the closed sampled loop), and the port is passive iff its
Hermitian part is positive semi-definite at every w (the rank-two structure gives the smallest
eigenvalue from four alias sums). Half that eigenvalue is the port's effective damping, Re Z(jw)
for a continuous port; for a virtual wall on a damped mass it gives Colgate and Schenkel's
b > K T / 2 + |B| (J. Robotic Systems 14(1), 1997). The fundamental Z_0 = Z_c + p_0 g_0 is what
a chirp of the output measures (:func:`port_frf`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import polygamma

from rdht import _validate
from rdht._validate import InputError
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel

# aliases summed on each side of the fundamental, with the 1/w^2 tail added in closed form
N_ALIASES = 200


# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OutputSide:
    """The transmission's output side and what couples it to a hand.

    Two ways to fix the joint with the plant's pole pair (:class:`JointModel`): give the
    transmission's stiffness, and the motor side (inertia, damping to ground) is solved, the
    transmission lossless; or give the motor side (everything before the sensing point as one
    inertia and its damping to ground, known from the parts), and the transmission's stiffness
    and its loss (a damper parallel to the stiffness, the material loss of cylinders, belts and
    hose) are solved. The second puts the mode's damping where the parts have it: an arm's slow
    mode moves the motor side against its damping to ground but barely strains the transmission.

    Parameters
    ----------
    stiffness_nm_per_rad : float or None
        Transmission stiffness, motor shaft to output shaft, Nm/rad, > 0; None when the motor
        side is given.
    link_inertia_kgm2 : float
        Output pulley and link, kg m^2, > 0.
    damping_nms_per_rad : float
        Friction after the sensing point as an equivalent viscous damping, Nm s/rad, > 0 (a
        sampled port without physical damping at high frequency is never passive).
    interface_stiffness_nm_per_rad : float
        The compliance between the link and what holds it (the bench's load cell, as a
        rotational stiffness b^2 k), Nm/rad, > 0; ``inf`` for a rigid grip.
    interface_damping_nms_per_rad : float
        Its damping, Nm s/rad, >= 0.
    handle_inertia_kgm2 : float
        The handle between the interface and the hand, kg m^2, >= 0.
    motor_inertia_kgm2 : float or None
        Everything before the sensing point as one inertia (rotor, pulley and the lines' fluid
        reflected to the pulley), kg m^2, > 0; None when the stiffness is given.
    motor_damping_nms_per_rad : float or None
        Its damping to ground (motor bearings, the lines' flow resistance), Nm s/rad, >= 0;
        given together with ``motor_inertia_kgm2``.
    friction_damping_nms_per_rad, friction_stiffness_nm_per_rad : float
        The friction after the sensing point in motion, as the quadrature and in-phase parts
        of its describing function (a damper and a spring to ground at the link), >= 0; added
        to ``damping_nms_per_rad`` in motion, not in the plant's pole (the identification's
        small motions leave a friction in its elastic regime, storing rather than
        dissipating).
    motor_friction_damping_nms_per_rad, motor_friction_stiffness_nm_per_rad : float
        The same for the friction before the sensing point (at the motor side), >= 0.
    """

    stiffness_nm_per_rad: float | None
    link_inertia_kgm2: float
    damping_nms_per_rad: float
    interface_stiffness_nm_per_rad: float = math.inf
    interface_damping_nms_per_rad: float = 0.0
    handle_inertia_kgm2: float = 0.0
    motor_inertia_kgm2: float | None = None
    motor_damping_nms_per_rad: float | None = None
    friction_damping_nms_per_rad: float = 0.0
    friction_stiffness_nm_per_rad: float = 0.0
    motor_friction_damping_nms_per_rad: float = 0.0
    motor_friction_stiffness_nm_per_rad: float = 0.0

    def __post_init__(self) -> None:
        motor = (self.motor_inertia_kgm2, self.motor_damping_nms_per_rad)
        if (motor[0] is None) != (motor[1] is None):
            raise InputError(
                f"motor_inertia_kgm2 and motor_damping_nms_per_rad go together, got {motor[0]!r} and {motor[1]!r}"
            )
        if (self.stiffness_nm_per_rad is None) == (motor[0] is None):
            raise InputError(
                "give either stiffness_nm_per_rad or the motor side (motor_inertia_kgm2, motor_damping_nms_per_rad), "
                f"not {'both' if motor[0] is not None else 'neither'}: the plant's pole fixes the other"
            )
        if self.motor_side_given:
            _validate.positive("motor_inertia_kgm2", self.motor_inertia_kgm2)
            _validate.non_negative("motor_damping_nms_per_rad", self.motor_damping_nms_per_rad)
        else:
            _validate.positive("stiffness_nm_per_rad", self.stiffness_nm_per_rad)
        _validate.positive("link_inertia_kgm2", self.link_inertia_kgm2)
        _validate.positive("damping_nms_per_rad", self.damping_nms_per_rad)
        k = _validate._float("interface_stiffness_nm_per_rad", self.interface_stiffness_nm_per_rad)
        if not (k > 0):
            raise InputError(f"interface_stiffness_nm_per_rad must be > 0 (inf for a rigid grip), got {k!r}")
        _validate.non_negative("interface_damping_nms_per_rad", self.interface_damping_nms_per_rad)
        _validate.non_negative("handle_inertia_kgm2", self.handle_inertia_kgm2)
        for name in (
            "friction_damping_nms_per_rad",
            "friction_stiffness_nm_per_rad",
            "motor_friction_damping_nms_per_rad",
            "motor_friction_stiffness_nm_per_rad",
        ):
            _validate.non_negative(name, getattr(self, name))

    @property
    def rigid_interface(self) -> bool:
        """Whether the link is held rigidly (no interface compliance)."""
        return math.isinf(self.interface_stiffness_nm_per_rad)

    @property
    def motor_side_given(self) -> bool:
        """Whether the motor side is given (the transmission's stiffness and loss then solved)."""
        return self.motor_inertia_kgm2 is not None


@dataclass(frozen=True)
class Arm:
    """A human arm at the joint: inertia, damping and stiffness about the joint's axis (the
    stiffness to a fixed posture).

    Parameters
    ----------
    stiffness_nm_per_rad : float
        >= 0, Nm/rad.
    damping_nms_per_rad : float
        >= 0, Nm s/rad.
    inertia_kgm2 : float
        >= 0, kg m^2.
    """

    stiffness_nm_per_rad: float
    damping_nms_per_rad: float
    inertia_kgm2: float

    def __post_init__(self) -> None:
        _validate.non_negative("stiffness_nm_per_rad", self.stiffness_nm_per_rad)
        _validate.non_negative("damping_nms_per_rad", self.damping_nms_per_rad)
        _validate.non_negative("inertia_kgm2", self.inertia_kgm2)


@dataclass(frozen=True)
class VirtualWall:
    """A spring-damper rendered on top of the torque loop: torque setpoint
    r[k] = -(K theta[k] + B (theta[k] - theta[k-1]) / T) from the sampled output angle.

    Parameters
    ----------
    stiffness_nm_per_rad : float
        K, finite, Nm/rad.
    damping_nms_per_rad : float
        B, finite, Nm s/rad (may be negative, as in Colgate and Schenkel's analysis).
    """

    stiffness_nm_per_rad: float
    damping_nms_per_rad: float = 0.0

    def __post_init__(self) -> None:
        _validate.finite("stiffness_nm_per_rad", self.stiffness_nm_per_rad)
        _validate.finite("damping_nms_per_rad", self.damping_nms_per_rad)

    def transfer(self, z, dt_s: float) -> np.ndarray:
        """H(z) = K + B (1 - 1/z) / T."""
        z = np.asarray(z, dtype=complex)
        return self.stiffness_nm_per_rad + self.damping_nms_per_rad * (1.0 - 1.0 / z) / dt_s


# ---------------------------------------------------------------------------------------------
# the sampled port: the pieces of its harmonic transfer function
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SampledPort:
    """A port whose torque is a continuous response to its motion plus a held sampled command.

    With Omega the port velocity and u the command (held over each sample, then through ``l``):
    torque = Z_c(s) Omega + L(s) ZOH(s) u*, and the command in the closed sampled loop is
    u* = S_y(z) [G_y Omega]* + T_r(z) r*, the setpoint r* = -H_v(z) [Omega / s]* for a virtual
    wall (zero otherwise). Each piece is a vectorized callable: ``z_c``, ``command_path`` (L)
    and ``g_y`` of s = j w (rad/s); ``loop`` of z gives the pair (S_y, T_r).
    """

    dt_s: float
    z_c: object
    command_path: object
    g_y: object
    loop: object
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        _validate.positive("dt_s", self.dt_s)

    def _pieces(self, freq_hz, n_aliases: int = N_ALIASES):
        """The wall-independent pieces at each frequency (rows) and alias (columns): D = 2 Re Z_c,
        p = L ZOH, g_loop = S_y G_y / T, g_wall = -T_r / (s T) (times H_v(z) for a wall), Z_c;
        the aliases w (rad/s), w_s, and z."""
        f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
        t = self.dt_s
        ws = 2.0 * np.pi / t
        k = np.arange(-n_aliases, n_aliases + 1)
        w0 = 2.0 * np.pi * f
        w = w0[:, None] + ws * k[None, :]
        s = 1j * w
        z = np.exp(1j * w0 * t)
        zoh = (1.0 - 1.0 / z)[:, None] / s  # (1 - e^{-sT}) / s, e^{-sT} the same at every alias
        zc = self.z_c(s)
        p = self.command_path(s) * zoh
        s_y, t_r = (np.broadcast_to(np.asarray(x, dtype=complex), z.shape) for x in self.loop(z))
        g_loop = s_y[:, None] * self.g_y(s) / t
        g_wall = -t_r[:, None] / (s * t)
        return 2.0 * zc.real, p, g_loop, g_wall, zc, w, ws, z

    def _harmonics(self, freq_hz, wall: VirtualWall | None, n_aliases: int = N_ALIASES, pieces=None):
        """(D, a, b, w, w_s, Z_0) at each frequency: the Hermitian part of the harmonic transfer
        function is diag(D) + a b^H + b a^H; Z_0 the fundamental."""
        d, p, g_loop, g_wall, zc, w, ws, z = pieces or self._pieces(freq_hz, n_aliases)
        g = g_loop if wall is None else g_loop + wall.transfer(z, self.dt_s)[:, None] * g_wall
        n = (w.shape[1] - 1) // 2
        return d, p, np.conj(g), w, ws, zc[:, n] + p[:, n] * g[:, n]

    def with_damping(self, damping_nms_per_rad: float) -> SampledPort:
        """The same port with a physical damper (Nm s/rad) added at it: its effective damping
        shifts by exactly that much."""
        b = _validate.finite("damping_nms_per_rad", damping_nms_per_rad)
        z_c = self.z_c
        return SampledPort(self.dt_s, lambda s: z_c(s) + b, self.command_path, self.g_y, self.loop, dict(self.meta))

    def impedance(self, freq_hz, wall: VirtualWall | None = None) -> np.ndarray:
        """The fundamental driving-point impedance Z_0(j w) (Nm s/rad): torque at w against a
        velocity at w, what a chirp of the port measures."""
        return self._harmonics(freq_hz, wall, n_aliases=0)[5]

    def effective_damping(self, freq_hz, wall: VirtualWall | None = None, tol: float = 1e-9) -> np.ndarray:
        """Half the smallest eigenvalue of the harmonic transfer function's Hermitian part at
        each frequency (Nm s/rad): the port is passive at w iff it is >= 0; for a continuous
        port it is Re Z(j w)."""
        d, a, b, w, ws, _ = self._harmonics(freq_hz, wall)
        return _smallest_eigenvalue(d, a, b, w, ws, tol) / 2.0


def _tail(w, ws, n):
    """sum over |k| > n of 1 / (w + k w_s)^2 for the fundamental w (closed form, trigamma)."""
    x = w / ws
    return (polygamma(1, n + 1 + x) + polygamma(1, n + 1 - x)) / ws**2


def _sums(d, a, b, w, ws, lam):
    """The alias sums of the rank-two test with D shifted by ``lam`` (per row): S_aa, S_bb,
    S_ab, each with its tail beyond the outermost aliases added as a 1/w^2 tail in closed form
    (the slowest decay any of them has: a held command's ZOH, or a sampled measurement of a
    motion with a direct 1/s response), scaled from the outermost terms."""
    return _AliasSums(d, a, b, w, ws).at(lam)


class _AliasSums:
    """What :func:`_sums` needs that does not depend on the shift (the numerators |a|^2, |b|^2
    and conj(a) b, the outermost aliases' w^2 and the closed-form tail) and the scratch arrays
    it fills: formed once per bisection, which evaluates the sums at up to a few hundred shifts
    of arrays of (frequencies x aliases), so that no evaluation allocates them again."""

    def __init__(self, d, a, b, w, ws) -> None:
        n = (w.shape[1] - 1) // 2
        self.d = d
        self.numerators = (np.abs(a) ** 2, np.abs(b) ** 2, np.conj(a) * b)
        self.w_first_sq, self.w_last_sq = w[:, 0] ** 2, w[:, -1] ** 2
        self.tail = _tail(w[:, n], ws, n) if n > 0 else None
        shape = np.broadcast_shapes(np.shape(d), *(np.shape(x) for x in self.numerators))
        self._inv = np.empty(shape)
        self._terms = {x.dtype: np.empty(shape, dtype=x.dtype) for x in self.numerators}

    def at(self, lam):
        """(S_aa, S_bb, S_ab) with D shifted by ``lam`` (per row), as :func:`_sums`."""
        inv = np.subtract(self.d, lam[:, None], out=self._inv)
        np.divide(1.0, inv, out=inv)
        out = []
        for num in self.numerators:
            terms = np.multiply(num, inv, out=self._terms[num.dtype])
            total = np.sum(terms, axis=1)
            if self.tail is not None:
                c = 0.5 * (terms[:, 0] * self.w_first_sq + terms[:, -1] * self.w_last_sq)
                total = total + c * self.tail
            out.append(total)
        return tuple(out)


def _rank_two_min(aa, bb, ab):
    """Smallest eigenvalue of I + a b^H + b a^H from |a|^2, |b|^2 and a^H b."""
    return 1.0 + ab.real - np.sqrt(np.maximum(aa * bb - ab.imag**2, 0.0))


def _smallest_eigenvalue(d, a, b, w, ws, tol):
    """Smallest eigenvalue of diag(D) + a b^H + b a^H per row, by bisection on the shift: the
    shifted matrix is positive definite iff its scaled rank-two test is positive."""
    dmin = d.min(axis=1)
    # a lower bound (Weyl): lambda_min >= min D - ||a b^H + b a^H|| >= min D - 2 |a| |b|
    na = np.sqrt(np.sum(np.abs(a) ** 2, axis=1))
    nb = np.sqrt(np.sum(np.abs(b) ** 2, axis=1) + 0.5 * (np.abs(b[:, 0]) ** 2 + np.abs(b[:, -1]) ** 2))
    lo = dmin - 2.0 * na * nb * 1.5 - 1e-12
    hi = dmin.copy()
    sums = _AliasSums(d, a, b, w, ws)
    for _ in range(60):  # the bound used an estimate of the tail: widen it until it holds
        bad = ~(_rank_two_min(*sums.at(lo)) > 0.0)
        if not np.any(bad):
            break
        lo = np.where(bad, dmin - 2.0 * (dmin - lo), lo)
    scale = np.maximum(np.abs(lo), np.abs(hi)) + 1e-300
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        ok = _rank_two_min(*sums.at(mid)) > 0.0
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
        if np.all(hi - lo <= tol * scale):
            break
    return 0.5 * (lo + hi)


def passive_at(port: SampledPort, freq_hz, wall: VirtualWall | None = None, pieces=None) -> np.ndarray:
    """True where the port's Hermitian part is positive definite (one pass, no bisection);
    ``pieces`` (``port._pieces(freq_hz)``) saves recomputing them wall after wall."""
    d, a, b, w, ws, _ = port._harmonics(freq_hz, wall, pieces=pieces)
    with np.errstate(divide="ignore", invalid="ignore"):
        test = _rank_two_min(*_sums(d, a, b, w, ws, np.zeros(d.shape[0]))) > 0.0
    return test & np.all(d > 0, axis=1)


# ---------------------------------------------------------------------------------------------
# the joint: SOPDT plant + output side, and its port with a controller
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointParameters:
    """The joint's lumped parameters with the output held as in the identification.

    Attributes
    ----------
    motor_inertia_kgm2 : float
        J_m, kg m^2.
    motor_damping_nms_per_rad : float
        d, the motor side's damping to ground, Nm s/rad.
    transmission_stiffness_nm_per_rad : float
        k, Nm/rad.
    transmission_damping_nms_per_rad : float
        c, the loss parallel to k, Nm s/rad (0 when k is given).
    """

    motor_inertia_kgm2: float
    motor_damping_nms_per_rad: float
    transmission_stiffness_nm_per_rad: float
    transmission_damping_nms_per_rad: float


@dataclass(frozen=True)
class _Joint:
    """The joint's lumped parameters in motion: motor side J_m, d and its spring to ground
    k_m, the transmission's k and c, the link's damping b_o and spring to ground k_o."""

    jm: float
    dm: float
    km: float
    k: float
    c: float
    bo: float
    ko: float


@dataclass(frozen=True)
class JointModel:
    """The torque-controlled joint's linear model (module docstring).

    The transmission between the motor side and the link is a stiffness k with a parallel loss
    c (K(s) = k + c s carries the torque); the measured torque is the stiffness's,
    k (theta_m - theta_o): the loss is the transmission's beside the sensed part (most of it is
    the input side's, before the sensing point), and a measured torque with a share
    proportional to the port's velocity would alias every velocity ripple at full strength
    into the sampled loop, whose harmonic passivity then has no bound. Of the motor side's inertia
    J_m and damping d and the transmission's k and c, the output side gives two (J_m and d, or k
    with c = 0) and the plant's pole pair, one complex equation, fixes the other two. The
    friction's describing-function parts act in motion only (:class:`OutputSide`).

    Parameters
    ----------
    plant : PlantModel
        T_d -> T_p with the output held as in the identification (sampled delay convention).
    output : OutputSide
    """

    plant: PlantModel
    output: OutputSide

    def __post_init__(self) -> None:
        jm, dm, k, c = self._sides()
        if not (jm > 0 and dm >= 0 and k > 0 and c >= 0):
            given = (
                f"a motor side of {self.output.motor_inertia_kgm2:g} kg m^2, {self.output.motor_damping_nms_per_rad:g} "
                "Nm s/rad"
                if self.output.motor_side_given
                else f"a transmission of {self.output.stiffness_nm_per_rad:g} Nm/rad"
            )
            why = (
                "the motor side does not fit the plant's pole"
                if self.output.motor_side_given
                else "the output side is too soft for the plant's frequency"
            )
            raise InputError(
                f"no physical joint gives the plant's poles ({self.plant.freq_hz:g} Hz, zeta {self.plant.zeta:g}) with "
                f"{given} and this output side (got J_m = {jm:.3g} kg m^2, d = {dm:.3g} Nm s/rad, k = {k:.3g} Nm/rad, "
                f"c = {c:.3g} Nm s/rad; all must be >= 0): {why}"
            )

    def _pole(self) -> complex:
        """The plant's pole pair's upper member (the larger real pole when overdamped), rad/s."""
        w, z = self.plant.omega_rad_s, self.plant.zeta
        if z < 1:
            return complex(-z * w, w * math.sqrt(1.0 - z * z))
        return complex(-z * w + w * math.sqrt(z * z - 1), 0)

    def _held_output(self, sp: complex) -> complex:
        """The held output's dynamic stiffness at ``sp`` (inf for a rigid grip): the link with its
        viscous damping on the interface to ground, as in the identification."""
        o = self.output
        if o.rigid_interface:
            return complex(math.inf)
        zo = o.link_inertia_kgm2 * sp**2 + o.damping_nms_per_rad * sp
        return zo + o.interface_stiffness_nm_per_rad + o.interface_damping_nms_per_rad * sp

    def _sides(self) -> tuple[float, float, float, float]:
        """(J_m, d, k, c) for which the held output has the plant's pole pair s_p. The motor's
        equation J_m s_p^2 + d s_p + K = K^2 / (Z_o(s_p) + K), with Z_o the held output's
        dynamic stiffness: for a given K linear in (J_m, d); for a given motor side
        M = -(J_m s_p^2 + d s_p) it gives K = M Z_o / (Z_o - M) in closed form."""
        o, sp = self.output, self._pole()
        zo = self._held_output(sp)
        if o.motor_side_given:
            jm, dm = float(o.motor_inertia_kgm2), float(o.motor_damping_nms_per_rad)
            m = -(jm * sp**2 + dm * sp)
            kk = m if math.isinf(zo.real) else m * zo / (zo - m)
            if sp.imag == 0:  # overdamped: one real equation, the loss taken as zero
                return jm, dm, float(kk.real), 0.0
            c = kk.imag / sp.imag
            return jm, dm, float(kk.real - c * sp.real), float(c)
        k = float(o.stiffness_nm_per_rad)
        w, z = self.plant.omega_rad_s, self.plant.zeta
        if sp.imag == 0:
            return k / w**2, 2 * z * w * k / w**2, k, 0.0
        rhs = -k + 0j if math.isinf(zo.real) else k * k / (zo + k) - k
        # J s^2 + d s = rhs: two real equations
        mat = np.array([[(sp**2).real, sp.real], [(sp**2).imag, sp.imag]])
        jm, dm = np.linalg.solve(mat, [rhs.real, rhs.imag])
        return float(jm), float(dm), k, 0.0

    def _joint(self) -> _Joint:
        """The lumped parameters in motion: :meth:`_sides` plus the friction's describing-function
        parts."""
        jm, dm, k, c = self._sides()
        o = self.output
        return _Joint(
            jm=jm,
            dm=dm + o.motor_friction_damping_nms_per_rad,
            km=o.motor_friction_stiffness_nm_per_rad,
            k=k,
            c=c,
            bo=o.damping_nms_per_rad + o.friction_damping_nms_per_rad,
            ko=o.friction_stiffness_nm_per_rad,
        )

    @property
    def identified(self) -> JointParameters:
        """The joint's parameters as the identification held it: given, or solved from the
        plant's pole."""
        return JointParameters(*self._sides())

    @property
    def motor_inertia_kgm2(self) -> float:
        """The motor side's inertia J_m, kg m^2 (given or solved from the plant's pole)."""
        return self._sides()[0]

    @property
    def motor_damping_nms_per_rad(self) -> float:
        """The motor side's damping to ground d as identified, Nm s/rad (given or solved)."""
        return self._sides()[1]

    @property
    def held_plant(self) -> PlantModel:
        """T_d -> T_p with theta_o = 0 exactly, friction in motion: an SOPDT (the motor side on
        the transmission and its friction spring, the sensed stiffness's share of the torque)."""
        j = self._joint()
        k_all = j.k + j.km
        w0 = math.sqrt(k_all / j.jm)
        zeta = (j.dm + j.c) / (2 * math.sqrt(k_all * j.jm))
        return PlantModel(w0 / (2 * math.pi), zeta, self.plant.delay_s, self.plant.gain * j.k / k_all)

    def held_transfer(self, z, dt_s: float) -> np.ndarray:
        """The sampled T_d -> T_p with theta_o = 0 exactly at ``z`` (exact ZOH at ``dt_s``, the
        plant's fractional delay), friction in motion: what the controller's loop sees while the
        port is held."""
        j = self._joint()
        a = np.array([[[0.0, 1.0], [-(j.k + j.km) / j.jm, -(j.dm + j.c) / j.jm]]])
        b = np.array([[0.0, self.plant.gain / j.jm]])
        phi, ga, gb, d = _zoh_delayed(a, b, dt_s, self.plant.delay_s)
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        eye = np.eye(2)
        x = np.linalg.solve(z[:, None, None] * eye - phi[0], (gb[0][None, :] + ga[0][None, :] / z[:, None])[..., None])
        return (x[..., 0] @ np.array([j.k, 0.0])) * z ** (-d)

    def port(self, controller: TorqueController | None) -> SampledPort:
        """The port at the link with ``controller`` running (None: the command held at zero,
        the transmission backdriven open loop)."""
        j = self._joint()
        jo = self.output.link_inertia_kgm2
        g, tau = self.plant.gain, self.plant.delay_s

        def motor(s):  # the motor side's dynamic stiffness to ground, over s
            return j.jm * s + j.dm + j.km / s

        def dm_(s):
            return j.jm * s * s + (j.dm + j.c) * s + j.k + j.km

        def z_c(s):
            return jo * s + j.bo + j.ko / s + (j.k + j.c * s) * motor(s) / dm_(s)

        def command_path(s):
            return -g * (j.k + j.c * s) / dm_(s) * np.exp(-s * tau)

        def g_y(s):  # the sensed torque, the stiffness's
            return -j.k * motor(s) / dm_(s)

        if controller is None:

            def off(z):
                return 0.0, 0.0

            return SampledPort(0.001, z_c, command_path, g_y, off, meta={"controller": None})
        dt = controller.dt
        a_c, b_c, c_c, d_c = controller.linear_state_space()

        def k_of(z):
            z = np.atleast_1d(np.asarray(z, dtype=complex))
            n = a_c.shape[0]
            m = z[:, None, None] * np.eye(n) - a_c[None]
            x = np.linalg.solve(m, np.broadcast_to(b_c, (z.size, *b_c.shape)))
            kk = np.einsum("ij,njk->nk", c_c, x) + d_c
            return kk[:, 0], kk[:, 1]  # setpoint -> u, measurement -> u

        def loop(z):
            kr, ky = k_of(z)
            den = 1.0 - ky * self.held_transfer(z, dt)
            return ky / den, kr / den

        return SampledPort(dt, z_c, command_path, g_y, loop, meta={"controller": controller.structure})

    # -- coupled with an arm -----------------------------------------------------------------
    def _chain(self, n: int, arm_k, arm_b, arm_j):
        """Mass, stiffness and damping matrices batched over ``n`` arms: degrees of freedom
        theta_m, theta_o and, behind a compliant interface, theta_h (handle and arm)."""
        j = self._joint()
        o = self.output
        nq = 2 if o.rigid_interface else 3
        mass = np.zeros((n, nq))
        stiff = np.zeros((n, nq, nq))
        damp = np.zeros((n, nq, nq))

        def couple(mat, i, k, v):
            mat[:, i, i] += v
            mat[:, i, k] -= v
            mat[:, k, i] -= v
            mat[:, k, k] += v

        mass[:, 0] = j.jm
        couple(stiff, 0, 1, j.k)
        couple(damp, 0, 1, j.c)
        stiff[:, 0, 0] += j.km
        damp[:, 0, 0] += j.dm
        stiff[:, 1, 1] += j.ko
        damp[:, 1, 1] += j.bo
        if o.rigid_interface:
            mass[:, 1] = o.link_inertia_kgm2 + o.handle_inertia_kgm2 + arm_j
        else:
            mass[:, 1] = o.link_inertia_kgm2
            mass[:, 2] = o.handle_inertia_kgm2 + arm_j
            couple(stiff, 1, 2, o.interface_stiffness_nm_per_rad)
            couple(damp, 1, 2, o.interface_damping_nms_per_rad)
        stiff[:, nq - 1, nq - 1] += arm_k
        damp[:, nq - 1, nq - 1] += arm_b
        if np.any(mass <= 0):
            raise InputError("the hand side needs an inertia > 0 (handle or arm) behind a compliant interface")
        return mass, stiff, damp

    def _continuous(self, arm_k, arm_b, arm_j):
        """(A, B, C) batched over arms: states the degrees of freedom of :meth:`_chain` and their
        rates; input the motor torque command (gain included), output T_p."""
        arm_k, arm_b, arm_j = (np.atleast_1d(np.asarray(x, dtype=float)) for x in (arm_k, arm_b, arm_j))
        n = arm_k.size
        mass, stiff, damp = self._chain(n, arm_k, arm_b, arm_j)
        nq = mass.shape[1]
        j = self._joint()
        a = np.zeros((n, 2 * nq, 2 * nq))
        a[:, :nq, nq:] = np.eye(nq)
        a[:, nq:, :nq] = -stiff / mass[:, :, None]
        a[:, nq:, nq:] = -damp / mass[:, :, None]
        b = np.zeros((n, 2 * nq))
        b[:, nq] = self.plant.gain / j.jm
        out = np.zeros(2 * nq)
        out[0], out[1] = j.k, -j.k
        return a, b, out

    def coupled_poles(self, controller: TorqueController, arms) -> np.ndarray:
        """Largest pole magnitude of the sampled closed loop with each arm held at the output
        (exact ZOH, exact fractional delay); < 1 is stable. ``arms``: an :class:`Arm` or a
        sequence of them, or a tuple of arrays (stiffness, damping, inertia)."""
        ks, bs, js = _arm_arrays(arms)
        a, b, c = self._continuous(ks, bs, js)
        return _closed_loop_radius(a, b, c, controller, self.plant.delay_s)


def _arm_arrays(arms):
    """(stiffness, damping, inertia) arrays from one arm, a sequence of arms (anything with the
    three attributes, e.g. :class:`Arm` or the twin's arm) or a tuple of three arrays."""
    if hasattr(arms, "stiffness_nm_per_rad"):
        arms = [arms]
    if isinstance(arms, tuple) and len(arms) == 3 and not isinstance(arms[0], Arm):
        return tuple(np.atleast_1d(np.asarray(x, dtype=float)) for x in arms)
    arms = list(arms)
    return (
        np.array([x.stiffness_nm_per_rad for x in arms], dtype=float),
        np.array([x.damping_nms_per_rad for x in arms], dtype=float),
        np.array([x.inertia_kgm2 for x in arms], dtype=float),
    )


def _expm(a: np.ndarray) -> np.ndarray:
    """exp of a batch of small matrices: (8, 8) Pade with scaling and squaring (one scaling
    for the batch, set by its largest 1-norm), batched in numpy (scipy's expm loops over a
    batch in Python)."""
    norm = float(np.max(np.sum(np.abs(a), axis=-2))) if a.size else 0.0
    sq = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    x = a / 2.0**sq
    q = 8
    c = [
        math.factorial(2 * q - k)
        * math.factorial(q)
        / (math.factorial(2 * q) * math.factorial(k) * math.factorial(q - k))
        for k in range(q + 1)
    ]
    eye = np.broadcast_to(np.eye(a.shape[-1]), a.shape)
    num = c[0] * eye
    den = c[0] * eye
    pw = eye
    for k in range(1, q + 1):
        pw = pw @ x
        num = num + c[k] * pw
        den = den + (-1) ** k * c[k] * pw
    e = np.linalg.solve(den, num)
    for _ in range(sq):
        e = e @ e
    return e


def _zoh_delayed(a, b, dt, delay_s):
    """Batched exact ZOH with an input delay (d + eps) dt: Phi, Gamma_a (input u[k-d-1]),
    Gamma_b (input u[k-d]) and d, as in :class:`rdht.model.plant.DiscretePlant`."""
    ratio = delay_s / dt
    d = math.floor(ratio + 1e-12)
    eps = max(0.0, ratio - d)
    if eps < 1e-12:
        eps = 0.0
    n, m = a.shape[0], a.shape[1]
    aug = np.zeros((n, m + 1, m + 1))
    aug[:, :m, :m] = a
    aug[:, :m, m] = b

    def block(t):
        e = _expm(aug * t)
        return e[:, :m, :m], e[:, :m, m]

    e1, g1 = block((1.0 - eps) * dt)  # Phi over the last (1 - eps) dt and its input integral
    if eps > 0:
        e2, g2 = block(eps * dt)
        phi = np.einsum("nij,njk->nik", e1, e2)
        gamma_a = np.einsum("nij,nj->ni", e1, g2)
    else:
        phi, gamma_a = e1, np.zeros_like(g1)
    return phi, gamma_a, g1, d


def _closed_loop_radius(a, b, c, controller: TorqueController, delay_s: float) -> np.ndarray:
    """Spectral radius of the sampled loop of :func:`_closed_loop_matrix`."""
    return np.max(np.abs(np.linalg.eigvals(_closed_loop_matrix(a, b, c, controller, delay_s))), axis=-1)


def _closed_loop_matrix(a, b, c, controller: TorqueController, delay_s: float) -> np.ndarray:
    """The sampled loop's state matrix, batched: plant x+ = Phi x + Ga u[k-d-1] + Gb u[k-d],
    y = C x, the controller's linear state space on (setpoint 0, y), a shift register of the
    last d + 1 commands."""
    dt = controller.dt
    phi, ga, gb, d = _zoh_delayed(a, b, dt, delay_s)
    ac, bc, cc, dc = controller.linear_state_space()
    bcy, dcy = bc[:, 1], float(dc[0, 1])
    n, m = a.shape[0], a.shape[1]
    nc = ac.shape[0]
    nh = d + 1  # u[k-1] ... u[k-d-1]
    size = m + nh + nc
    big = np.zeros((n, size, size))
    ip, ic = slice(0, m), slice(m + nh, size)
    # u[k] = Cc xc + Dcy C x
    u_row = np.zeros((n, size))
    u_row[:, ip] = dcy * c[None, :]
    u_row[:, ic] = cc[0][None, :]

    def hist(j):  # row giving u[k-j] in terms of the state (j = 0: u[k])
        if j == 0:
            return u_row
        r = np.zeros((n, size))
        r[:, m + j - 1] = 1.0
        return r

    big[:, ip, ip] = phi
    big[:, ip, :] += ga[:, :, None] * hist(d + 1)[:, None, :] + gb[:, :, None] * hist(d)[:, None, :]
    big[:, m, :] = u_row  # new u[k-1] = u[k]
    for j in range(1, nh):
        big[:, m + j, m + j - 1] = 1.0
    big[:, ic, ic] = ac[None]
    big[:, ic, ip] = bcy[None, :, None] * c[None, None, :]
    return big


# ---------------------------------------------------------------------------------------------
# results: passivity, the stable region, the Z-width
# ---------------------------------------------------------------------------------------------


def port_grid_hz(dt_s: float, n: int = 400, f_lo_hz: float = 0.1) -> np.ndarray:
    """Frequencies for a passivity scan: logarithmic from ``f_lo_hz`` to just below Nyquist,
    plus Nyquist itself (where a virtual damper's backward difference costs most)."""
    nyq = 0.5 / dt_s
    return np.concatenate([np.geomspace(f_lo_hz, nyq * 0.999, n - 1), [nyq]])


@dataclass(frozen=True)
class Passivity:
    """The port's passivity verdict.

    Attributes
    ----------
    passive : bool
        The effective damping is >= 0 at every frequency of the scan.
    min_real_part : float
        Its minimum, Nm s/rad (Re Z for a continuous port; half the smallest eigenvalue of
        the harmonic transfer function's Hermitian part for a sampled one).
    freq_hz_at_min : float
    non_passive_band_hz : tuple of (lo, hi)
        The frequency ranges of the scan where it is negative, Hz.
    freq_hz, effective_damping : ndarray
        The scan.
    """

    passive: bool
    min_real_part: float
    freq_hz_at_min: float
    non_passive_band_hz: tuple
    freq_hz: np.ndarray = field(repr=False, compare=False)
    effective_damping: np.ndarray = field(repr=False, compare=False)


def _bands(f, negative) -> tuple:
    out, i, n = [], 0, negative.size
    while i < n:
        if negative[i]:
            j = i
            while j + 1 < n and negative[j + 1]:
                j += 1
            out.append((float(f[i]), float(f[j])))
            i = j + 1
        else:
            i += 1
    return tuple(out)


def passivity(port: SampledPort, wall: VirtualWall | None = None, freq_hz=None) -> Passivity:
    """Passivity of ``port`` (with ``wall`` rendered on top) over a frequency scan.

    Parameters
    ----------
    port : SampledPort
    wall : VirtualWall, optional
        A spring-damper rendered on top of the torque loop; None: the torque loop alone.
    freq_hz : array, optional
        Frequencies (Hz, > 0); default :func:`port_grid_hz` (0.1 Hz to Nyquist, Nyquist included).

    Examples
    --------
    >>> import numpy as np
    >>> port = SampledPort(1e-3, lambda s: 0.1 * s + 1.0, lambda s: -np.ones_like(s),
    ...                    lambda s: np.zeros_like(s), lambda z: (0.0, 1.0))
    >>> round(1.0 - passivity(port, VirtualWall(1000.0, 0.3)).min_real_part, 3)  # K T / 2 + |B|
    0.8
    """
    f = port_grid_hz(port.dt_s) if freq_hz is None else np.asarray(freq_hz, dtype=float)
    return _verdict(f, port.effective_damping(f, wall))


def _verdict(f, r) -> Passivity:
    """The verdict on an effective damping ``r`` known at the frequencies ``f``."""
    i = int(np.argmin(r))
    # fields in order: passive, min_real_part, freq_hz_at_min, non_passive_band_hz, the scan
    return Passivity(bool(np.all(r >= 0.0)), float(r[i]), float(f[i]), _bands(f, r < 0.0), f, r)


@dataclass(frozen=True)
class ArmEnvelope:
    """Ranges of a human joint's impedance (inclusive), from the literature.

    Parameters
    ----------
    name : str
    stiffness_nm_per_rad, damping_nms_per_rad, inertia_kgm2 : (float, float)
        (low, high), each >= 0 and low <= high.
    """

    name: str
    stiffness_nm_per_rad: tuple
    damping_nms_per_rad: tuple
    inertia_kgm2: tuple

    def __post_init__(self) -> None:
        for nm in ("stiffness_nm_per_rad", "damping_nms_per_rad", "inertia_kgm2"):
            rng = getattr(self, nm)
            if not (isinstance(rng, (tuple, list)) and len(rng) == 2):
                raise InputError(f"{nm} must be a (low, high) pair, got {rng!r}")
            lo = _validate.non_negative(f"{nm} low", rng[0])
            hi = _validate.non_negative(f"{nm} high", rng[1])
            if not lo <= hi:
                raise InputError(f"{nm} must have low <= high, got ({lo!r}, {hi!r})")
            object.__setattr__(self, nm, (lo, hi))

    def contains(self, other: ArmEnvelope) -> bool:
        """Whether every range of ``other`` lies within this envelope's."""
        return all(
            getattr(self, nm)[0] <= getattr(other, nm)[0] and getattr(other, nm)[1] <= getattr(self, nm)[1]
            for nm in ("stiffness_nm_per_rad", "damping_nms_per_rad", "inertia_kgm2")
        )


@dataclass(frozen=True)
class RegionPoint:
    """One arm of the stable region: its stiffness (Nm/rad), damping (Nm s/rad) and inertia
    (kg m^2), the verdict and the sampled loop's largest pole radius (NaN from a measured port)."""

    stiffness_nm_per_rad: float
    damping_nms_per_rad: float
    inertia_kgm2: float
    stable: bool
    pole_radius: float


def stable_region(
    model: JointModel,
    controller: TorqueController,
    envelope: ArmEnvelope,
    n_stiffness: int = 40,
    n_damping: int = 40,
    inertias_kgm2=None,
) -> tuple[RegionPoint, ...]:
    """The coupled-stability map over ``envelope``, each point the sampled closed loop's verdict.

    Parameters
    ----------
    model : JointModel
    controller : TorqueController
    envelope : ArmEnvelope
        The arm's ranges; stiffness and damping are spaced logarithmically (linearly from 0).
    n_stiffness, n_damping : int
        Grid points per axis, >= 2.
    inertias_kgm2 : sequence of float, optional
        Arm inertias (kg m^2); default the envelope's low and high inertia.
    """
    if not (n_stiffness >= 2 and n_damping >= 2):
        raise InputError(f"the region needs at least 2 x 2 points, got {n_stiffness} x {n_damping}")
    ks = _axis(envelope.stiffness_nm_per_rad, n_stiffness)
    bs = _axis(envelope.damping_nms_per_rad, n_damping)
    js = envelope.inertia_kgm2 if inertias_kgm2 is None else tuple(float(j) for j in inertias_kgm2)
    out = []
    for j in dict.fromkeys(js):
        kk, bb = np.meshgrid(ks, bs, indexing="ij")
        rad = model.coupled_poles(controller, (kk.ravel(), bb.ravel(), np.full(kk.size, j)))
        out += [
            RegionPoint(float(k), float(b), float(j), bool(r < 1.0), float(r))
            for k, b, r in zip(kk.ravel(), bb.ravel(), rad, strict=True)
        ]
    return tuple(out)


def _axis(rng, n):
    lo, hi = rng
    if lo == hi:
        return np.array([lo])
    if lo > 0:
        return np.geomspace(lo, hi, n)
    return np.linspace(lo, hi, n)


@dataclass(frozen=True)
class ZWidthPoint:
    """One virtual damping (Nm s/rad) of the Z-width and the largest virtual stiffness that
    stays passive with it (Nm/rad; None when not even K = 0 is)."""

    damping_nms_per_rad: float
    max_stiffness_nm_per_rad: float | None  # None: not passive even without a spring


def zwidth(
    port: SampledPort,
    dampings_nms_per_rad,
    stiffness_max_nm_per_rad: float = 1e5,
    rtol: float = 1e-3,
    freq_hz=None,
) -> tuple[ZWidthPoint, ...]:
    """The Z-width: for each virtual damping B, the largest virtual stiffness K for which the
    port with the wall K, B stays passive (None where even K = 0 is not).

    Parameters
    ----------
    port : SampledPort
    dampings_nms_per_rad : sequence of float
        Virtual dampings B, Nm s/rad.
    stiffness_max_nm_per_rad : float
        Upper end of the search, Nm/rad (returned when still passive there).
    rtol : float
        Relative resolution of the bisection.
    freq_hz : array, optional
        Frequency scan (Hz); default 200 points of :func:`port_grid_hz`.
    """
    f = port_grid_hz(port.dt_s, n=200) if freq_hz is None else np.asarray(freq_hz, dtype=float)
    out = []
    pieces = port._pieces(f)
    for b in np.atleast_1d(np.asarray(dampings_nms_per_rad, dtype=float)):

        def ok(k, b=b):
            return bool(np.all(passive_at(port, f, VirtualWall(float(k), float(b)), pieces=pieces)))

        if not ok(0.0):
            out.append(ZWidthPoint(float(b), None))
            continue
        if ok(stiffness_max_nm_per_rad):
            out.append(ZWidthPoint(float(b), float(stiffness_max_nm_per_rad)))
            continue
        lo, hi = 0.0, float(stiffness_max_nm_per_rad)
        while hi - lo > rtol * max(hi, 1e-9):
            # geometric steps down while nothing passive is known (the search spans decades)
            mid = 0.5 * (lo + hi) if lo > 0 else math.sqrt(max(hi, 1e-300) * 1e-3) if hi > 1.0 else 0.5 * hi
            if ok(mid):
                lo = mid
            else:
                hi = mid
        out.append(ZWidthPoint(float(b), lo))
    return tuple(out)


# ---------------------------------------------------------------------------------------------
# a measured port: FRF of -T_o / omega_o and its grade
# ---------------------------------------------------------------------------------------------


def port_frf(theta_o_rad, torque_o_nm, fs_hz: float, segment_s: float = 2.0):
    """The port's driving-point impedance Z(j w) = -T_o / (j w theta_o) (Nm s/rad) from a
    record of the output angle and the load cell's torque (the link pushing on what holds
    it), H1 with coherence (:func:`rdht.ident.frf.estimate_frf`).

    Parameters
    ----------
    theta_o_rad : array
        Output angle, rad.
    torque_o_nm : array
        Load-cell torque, Nm.
    fs_hz : float
        Sample rate, Hz.
    segment_s : float
        Welch segment, s (resolution 1 / segment_s Hz).
    """
    from rdht.ident.frf import FrequencyResponse, estimate_frf

    fr = estimate_frf(
        np.asarray(theta_o_rad, float), -np.asarray(torque_o_nm, float), fs_hz=fs_hz, segment_s=segment_s, warn=False
    )
    keep = fr.freq_hz > 0
    w = 2 * np.pi * fr.freq_hz[keep]
    return FrequencyResponse(
        freq_hz=fr.freq_hz[keep],
        response=fr.response[keep] / (1j * w),
        coherence=fr.coherence[keep],
        n_averages=fr.n_averages[keep],
        sample_period_s=fr.sample_period_s,
        meta={"quantity": "port impedance, Nm s/rad"},
    )


def grade_port_frf(frf, band_hz=(1.0, 150.0)) -> tuple[str, tuple]:
    """("good" | "poor", reasons): the coherence rule :func:`rdht.ident.fit.fit_sopdt` grades
    a fit by (too little of the band with coherence >= 0.9)."""
    from rdht.ident.fit import COHERENT_MIN

    b = frf.band(*band_hz)
    reasons = []
    coh = b.coherence[np.isfinite(b.coherence)]
    if b.freq_hz.size == 0:
        reasons.append(f"the port FRF has no points in {band_hz[0]:g}-{band_hz[1]:g} Hz")
    elif coh.size < max(8, b.freq_hz.size // 2):
        reasons.append("the port FRF carries no coherence for most of the band: its quality cannot be graded")
    else:
        frac = float(np.mean(coh >= 0.9))
        if frac < COHERENT_MIN:
            reasons.append(
                f"only {frac:.0%} of the band has coherence >= 0.9 (too little coherent data; at least "
                f"{COHERENT_MIN:.0%} needed)"
            )
    return ("poor" if reasons else "good"), tuple(reasons)


def measured_passivity(frf) -> Passivity:
    """Passivity read off a measured port FRF: Re Z of the fundamental (a chirp measures no
    aliases, so this is an upper bound on the sampled port's effective damping)."""
    return _verdict(frf.freq_hz, frf.response.real)


def _hand_impedance(output: OutputSide, k, b, j, s):
    """The impedance the link sees from the interface, handle and arm (Nm s/rad), at s."""
    zh = (j + output.handle_inertia_kgm2) * s + b + k / s
    if output.rigid_interface:
        return zh
    zi = output.interface_damping_nms_per_rad + output.interface_stiffness_nm_per_rad / s
    return zi * zh / (zi + zh)


def nyquist_stable(freq_hz, port_impedance, output: OutputSide, arms, extend: float = 100.0) -> np.ndarray:
    """Coupled stability from a port impedance known on a frequency grid (a measured FRF).

    The loop of port and hand is stable iff g = 1 + Z_port Y_hand has no zeros in the right
    half plane; Y_hand (the interface's admittance plus the handle-and-arm's) is passive and
    Z_port (the port held still) is stable, so g has no poles there. With g -> 1 at w -> 0 and
    g ~ j w J / c_i (phase pi/2; 0 with a rigid or undamped interface) at w -> infinity, the
    Nyquist contour gives: stable iff the phase of g over w > 0 rises by that asymptotic phase
    and not by a further turn. Beyond the grid the port is extended by its end behaviour
    (constant below, inertia-like above, ``extend`` x each way); aliasing is not in a measured
    fundamental.
    """
    f = np.asarray(freq_hz, dtype=float)
    zp = np.asarray(port_impedance, dtype=complex)
    lo = np.geomspace(f[0] / extend, f[0], 40, endpoint=False)
    hi = np.geomspace(f[-1], f[-1] * extend, 41)[1:]
    fx = np.concatenate([lo, f, hi])
    zx = np.concatenate([np.full(lo.size, zp[0]), zp, zp[-1] * hi / f[-1]])
    s = 2j * np.pi * fx
    ks, bs, js = _arm_arrays(arms)
    zh = _hand_impedance(output, ks[:, None], bs[:, None], js[:, None], s[None, :])
    g = 1.0 + zx[None, :] / zh
    ph = np.unwrap(np.angle(g), axis=1)
    damped = not output.rigid_interface and output.interface_damping_nms_per_rad > 0
    phi_inf = 0.5 * np.pi if damped else 0.0
    return np.abs(ph[:, -1] - ph[:, 0] - phi_inf) < np.pi


@dataclass(frozen=True)
class InteractionReport:
    """What ``rdht hri`` prints: the port's passivity, the stable region over a human envelope
    and the Z-width (``to_dict`` gives the JSON)."""

    passivity: Passivity
    region: tuple
    zwidth: tuple
    envelope: ArmEnvelope
    source: str
    notes: tuple = ()
    fit_quality: str | None = None
    reasons: tuple = ()
    added_damping_nms_per_rad: float = 0.0
    zwidth_added: tuple = ()

    def to_dict(self) -> dict:
        """The report as ``rdht hri --json`` prints it."""
        d = {
            "passive": self.passivity.passive,
            "min_real_part": self.passivity.min_real_part,
            "freq_hz_at_min": self.passivity.freq_hz_at_min,
            "non_passive_band_hz": [list(b) for b in self.passivity.non_passive_band_hz],
            "stable_region": [
                {
                    "stiffness_nm_per_rad": p.stiffness_nm_per_rad,
                    "damping_nms_per_rad": p.damping_nms_per_rad,
                    "inertia_kgm2": p.inertia_kgm2,
                    "stable": p.stable,
                }
                for p in self.region
            ],
            "zwidth": [
                {"damping_nms_per_rad": z.damping_nms_per_rad, "max_stiffness_nm_per_rad": z.max_stiffness_nm_per_rad}
                for z in self.zwidth
            ],
            "human": {
                "name": self.envelope.name,
                "stiffness_nm_per_rad": list(self.envelope.stiffness_nm_per_rad),
                "damping_nms_per_rad": list(self.envelope.damping_nms_per_rad),
                "inertia_kgm2": list(self.envelope.inertia_kgm2),
            },
            "source": self.source,
            "notes": list(self.notes),
        }
        if self.zwidth_added:
            d["zwidth_added_damping_nms_per_rad"] = self.added_damping_nms_per_rad
            d["zwidth_with_added_damping"] = [
                {"damping_nms_per_rad": z.damping_nms_per_rad, "max_stiffness_nm_per_rad": z.max_stiffness_nm_per_rad}
                for z in self.zwidth_added
            ]
        if self.fit_quality is not None:
            d["fit_quality"] = self.fit_quality
            d["reasons"] = list(self.reasons)
        return d


ZWIDTH_DAMPINGS = (0.0, 0.05, 0.1, 0.2, 0.5, 1.0)


def analyze(
    model: JointModel,
    controller: TorqueController,
    envelope: ArmEnvelope,
    n_grid: int = 40,
    zwidth_dampings=ZWIDTH_DAMPINGS,
) -> InteractionReport:
    """The model's report: passivity of the sampled port, the region over ``envelope`` and the
    Z-width. A port that is not passive on its own has no Z-width; the report then adds the
    Z-width with the physical damping it lacks added at the port (1.25 x -min_real_part).

    Parameters
    ----------
    model : JointModel
    controller : TorqueController
    envelope : ArmEnvelope
    n_grid : int
        Region points per axis (``n_grid`` x ``n_grid`` at the envelope's two inertias).
    zwidth_dampings : sequence of float
        Virtual dampings of the Z-width, Nm s/rad.
    """
    port = model.port(controller)
    pas = passivity(port)
    added, zw_added, notes = 0.0, (), ()
    if not pas.passive:
        added = 1.25 * -pas.min_real_part
        zw_added = zwidth(port.with_damping(added), zwidth_dampings)
        notes = (
            f"the port is not passive on its own: no virtual wall renders passively without "
            f"{-pas.min_real_part:.3g} Nm s/rad more physical damping at the output",
        )
    return InteractionReport(
        passivity=pas,
        region=stable_region(model, controller, envelope, n_grid, n_grid),
        zwidth=zwidth(port, zwidth_dampings),
        envelope=envelope,
        source="model",
        notes=notes,
        added_damping_nms_per_rad=added,
        zwidth_added=zw_added,
    )


def analyze_frf(frf, output: OutputSide, envelope: ArmEnvelope, n_grid: int = 40) -> InteractionReport:
    """The measured port's report: passivity of the fundamental, the region by the Nyquist
    test of :func:`nyquist_stable`; no Z-width (a port FRF holds no setpoint path)."""
    quality, reasons = grade_port_frf(frf)
    # the coherent points only: noise where the chirp put no energy is no impedance
    coh = frf.coherence
    keep = ~np.isfinite(coh) | (coh >= 0.9)
    if np.count_nonzero(keep) < 8:
        raise InputError("the port FRF has fewer than 8 points with coherence >= 0.9: nothing to analyse")
    frf = type(frf)(
        frf.freq_hz[keep], frf.response[keep], coh[keep], frf.n_averages[keep], frf.sample_period_s, dict(frf.meta)
    )
    ks = _axis(envelope.stiffness_nm_per_rad, n_grid)
    bs = _axis(envelope.damping_nms_per_rad, n_grid)
    region = []
    for j in dict.fromkeys(envelope.inertia_kgm2):
        kk, bb = np.meshgrid(ks, bs, indexing="ij")
        ok = nyquist_stable(frf.freq_hz, frf.response, output, (kk.ravel(), bb.ravel(), np.full(kk.size, j)))
        region += [
            RegionPoint(float(k), float(b), float(j), bool(o), math.nan)
            for k, b, o in zip(kk.ravel(), bb.ravel(), ok, strict=True)
        ]
    return InteractionReport(
        passivity=measured_passivity(frf),
        region=tuple(region),
        zwidth=(),
        envelope=envelope,
        source="port FRF",
        notes=(
            "passivity from the measured fundamental at its points of coherence >= 0.9 (an upper bound on "
            "the sampled port's effective damping)",
            "no Z-width: a port FRF does not hold the setpoint path a virtual wall acts through",
        ),
        fit_quality=quality,
        reasons=reasons,
    )


def read_port_frf(path, segment_s: float = 2.0):
    """A port FRF from a file: an FRF file (``freq_hz, re, im[, coherence]``, Nm s/rad) as
    such, or a port-chirp log (columns ``t``, ``theta_o`` in rad, ``T_o`` in Nm, as
    ``rdht bench hri-chirp`` writes and a bench with an output encoder records) identified by
    :func:`port_frf`."""
    from rdht.ident import io

    if io.is_frf_file(path):
        return io.read_frf(path)
    log = io.read_log(path, ["theta_o", "T_o"])
    if log.duration_s < 2 * segment_s:
        raise InputError(f"{path}: a port-chirp log needs at least {2 * segment_s:g} s, got {log.duration_s:g} s")
    return port_frf(log["theta_o"], log["T_o"], log.fs_hz, segment_s=segment_s)
