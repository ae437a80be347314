"""The twin's compiled physics: a nonlinear model of the bench with distributed hose lines,
stepped per 1 kHz tick.

Per side (A, B) of the antagonistic pair, the hose is a distributed line of ``n_seg``
segments: each segment a fluid inertance with (oscillatory-flow) friction, each node the
hose's compliance of its length. The end nodes also hold the cylinders: the proximal node
the input cylinder, belt and diaphragm; the distal node the output ones, whose pressure the
distal sensor reads. Node pressure p = max(0, p0 + (V + w) / C), a compliance around the
preload that never goes below zero (the diaphragm unloads, the belt goes slack), whose wall
term w is beta dV/dt (Kelvin-Voigt: the cylinders' ends, and a hose wall without relaxation) or
a relaxation state per pair of interior nodes (the hose wall as a standard linear solid, the
paper bench's). The line carries the fluid's inertia and the hose's compliance where they are,
so its own modes (the first above 170 Hz at 1.5 m; ``twin.linear`` gives them) and its wave
transit are in the model; the calibration
(Table I and the measured 230 Nm/rad) puts most compliance in the cylinders and belts, and
more of it at the input end, so the first mode is the fluid column on the output end while
the static stiffness has every compliance in series.

The motor (current-loop lag, cogging and its imperfect compensation, Coulomb and viscous
friction) drives the input pistons; the output pulley and link carry the load cell at the tip;
behind the load cell sits the environment: pinned to ground (clamped), a handle alone (free),
a handle held by a hand (a mass-spring-damper), or a hand imposing a motion. The load cell
is the spring between the link and what holds it, as on the bench.

Friction (bearings, seals, diaphragm hysteresis) follows the Dahl model: elastic for the
sub-millimetre motions of a clamped test, Coulomb once the motion exceeds a break-away
displacement. The output side's Coulomb level grows with the transmitted torque (belt and
diaphragm losses under load). Integration: drift-kick-drift (leapfrog) at ``n_sub`` substeps
per sample, second order, so the integration adds no lag of order h to the response; the
current loop by its exact exponential. The command path has an explicit (software) delay.
The two sides' lines are driven by opposite piston flows, so until one side reaches the
pressure floor side B is side A negated: the loop then steps side A alone (see the lines'
section below), and the first tick in which a node reaches the floor is taken again with both.

The flat float arrays ``p`` (parameters) and ``x`` (state) are laid out by the declared field
lists below; :data:`P` and :data:`X` hold the indices, :func:`state_by_name` reads a state back.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from rdht.control import kernel as ctl_kernel

from .params import TwinParams

# --- the one declared layout of the flat arrays ------------------------------------------------
PARAM_FIELDS = (
    # motor and drive
    "jm",
    "tau_i",
    "tlim",
    "cog_a",
    "cog_n",
    "cog_g",
    "cog_p",
    "fc_m",
    "b_m",
    "thc_m",
    # transmission: A_e r, line discretisation, per-node compliance and loss times, preload
    "aer",
    "n_seg",
    "i_seg",
    "r_seg",
    "c_prox",
    "c_int",
    "c_dist",
    "beta_prox",
    "beta_int",
    "beta_dist",
    "tau_int",
    "p0",
    # output side friction (Coulomb at no load, growth per Nm transmitted, viscous, break-away)
    "fc_o",
    "mu_o",
    "b_o",
    "thc_o",
    # link, load cell, what holds the tip (node mass, pinned flag, stiffness, damping)
    "jo",
    "lever",
    "k_lc",
    "c_lc",
    "m_tip",
    "pinned",
    "k_env",
    "c_env",
    # sensors
    "gain_a",
    "gain_b",
    "off_a",
    "off_b",
    "q_p",
    "p_range",
    "q_lc",
    "lc_cap",
    "q_enc",
    # timing: sample period, substeps, command delay in substeps, ring length
    "dt",
    "n_sub",
    "d_sub",
    "n_ring",
    # derived once here for the substep loop: current-loop decay per substep and its average
    # over the substep, h / I_seg,
    # 1 / (1 + h R_seg / I_seg), the hose wall's relaxation over a substep (exp(-h / tau) and
    # beta (1 - exp(-h / tau)) / C_seg, see _line), cos and sin of the cogging compensation's phase error
    "decay",
    "decay_avg",
    "h_i",
    "damp",
    "wall_e",
    "wall_g",
    "cog_cp",
    "cog_sp",
    # reciprocals the substep loop multiplies by: the nodes' compliances (proximal, interior,
    # distal), Dahl break-away angles, the tip's node mass
    "inv_c_prox",
    "inv_c_int",
    "inv_c_dist",
    "inv_thc_m",
    "inv_thc_o",
    "inv_m_tip",
    # and the sensors' quantisation steps' reciprocals
    "inv_q_p",
    "inv_q_lc",
    "inv_q_enc",
    # the substep h, 1 / dt, h / J_m, 1 / J_o
    "h",
    "inv_dt",
    "h_jm",
    "inv_jo",
)
P = namedtuple("ParamIndex", PARAM_FIELDS)(*range(len(PARAM_FIELDS)))
N_PARAMS = len(PARAM_FIELDS)

# scalar state; the two lines follow (per side: n_seg flows, then n_seg + 1 node volumes, then
# the n_seg + 1 nodes' hose-wall relaxation pressures, Pa: one per pair of interior nodes, at
# the pair's first, the others stay 0)
# (motor angle, speed, torque, friction; output angle, speed, acceleration, friction; then the
# tip's position and velocity and the substep count)
_DRIVE_STATE = ("theta_m", "omega_m", "torque_m", "fric_m", "theta_o", "omega_o", "accel_o", "fric_o")
STATE_FIELDS = (*_DRIVE_STATE, "tip_pos", "tip_vel", "tick")
X = namedtuple("StateIndex", STATE_FIELDS)(*range(len(STATE_FIELDS)))
N_SCALAR_STATE = len(STATE_FIELDS)

# logged channels (pressures in Pa, torques in Nm, angles in rad)
CHANNELS = ("T_d", "T_p", "T_o", "p_A", "p_B", "theta_m", "T_p_true", "theta_o", "T_o_true", "T_m")
C = namedtuple("ChannelIndex", CHANNELS)(*range(len(CHANNELS)))
N_CHANNELS = len(CHANNELS)
C_TD, C_TP, C_TO, C_PA, C_PB, C_THM, C_TP_TRUE, C_THO, C_TO_TRUE, C_TM = C


# the names of the earlier hand-numbered layout that per-sample callers may use, from the
# declared layout (the old line and chamber fields have no counterpart)
P_AER, P_LEVER, P_DT, P_NSUB, P_DSUB, P_NRING = P.aer, P.lever, P.dt, P.n_sub, P.d_sub, P.n_ring
X_THM, X_WM, X_TM, X_THO, X_WO, X_J = X.theta_m, X.omega_m, X.torque_m, X.theta_o, X.omega_o, X.tick


def state_size(n_seg: int) -> int:
    """Length of the state vector for a line of ``n_seg`` segments per side."""
    return N_SCALAR_STATE + 2 * (3 * n_seg + 2)


def line_offsets(n_seg: int) -> tuple[int, int, int, int]:
    """Start of (flows A, volumes A, flows B, volumes B) in the state vector (each side's
    volumes are followed by its nodes' wall states)."""
    qa = N_SCALAR_STATE
    va = qa + n_seg
    qb = va + 2 * (n_seg + 1)
    vb = qb + n_seg
    return qa, va, qb, vb


def pack(
    params: TwinParams,
    tip_mass_kg: float,
    tip_damping_n_s_m: float,
    tip_stiffness_n_m: float,
    sensor_gains=(1.0, 1.0),
    sensor_offsets_pa=(0.0, 0.0),
) -> np.ndarray:
    """Flatten ``params`` and what holds the tip behind the load cell: a mass (kg, on top of the
    handle; ``math.inf`` = pinned to ground, the clamped test) on a spring and damper to the
    reference motion (N/m, N s/m at the lever b)."""
    m, t, o, s = params.motor, params.transmission, params.output, params.sensors
    n = t.line_segments
    # substeps: at least the requested ones, and enough for stability of the explicit parts:
    # the stiffest line segment (frequency 2 / sqrt(I_seg C_seg), above the line model's
    # highest mode) inside the leapfrog's limit h w < 2 with a margin (h w <= 1.8), and each
    # end's Kelvin-Voigt loss (damping rate beta w^2 for the rotor / link on that end's
    # compliance, and for the end node on its segment) with h beta w^2 <= 1, and the hose
    # wall (:func:`_wall_substeps`)
    i_seg, c_seg = t.hose_inertance_kg_m4 / n, t.hose_compliance_m3_pa / n
    c_p = t.input_side_compliance_m3_pa + 0.5 * c_seg
    c_d = t.output_side_compliance_m3_pa + 0.5 * c_seg
    k2 = 2.0 * t.torque_per_pa_m3**2
    h_max = min(
        1.8 * math.sqrt(i_seg * c_seg) / 2.0,
        1.0 / max(t.input_side_loss_s * max(k2 / c_p / params.motor_side_inertia_kg_m2, 1.0 / (i_seg * c_p)), 1e-30),
        1.0 / max(t.output_side_loss_s * max(k2 / c_d / o.link_inertia_kg_m2, 1.0 / (i_seg * c_d)), 1e-30),
    )
    n_sub = _wall_substeps(
        max(params.substeps, math.ceil(params.sample_period_s / h_max)),
        params.sample_period_s,
        4.0 / (i_seg * c_seg),
        t.hose_wall_loss_s,
        t.hose_wall_relaxation_s,
    )
    h = params.sample_period_s / n_sub
    wall_e = math.exp(-h / t.hose_wall_relaxation_s) if t.hose_wall_relaxation_s > 0.0 else 0.0
    pinned = math.isinf(tip_mass_kg)
    m_tip = 0.0 if pinned else o.handle_mass_kg + tip_mass_kg
    d_sub = t.command_delay_s / h  # in substeps, fractional
    tau_i = m.current_loop_time_constant_s
    decay = 1.0 - math.exp(-h / tau_i)
    i_seg, r_seg = t.hose_inertance_kg_m4 / n, t.hose_resistance_pa_s_m3 / n
    q_p = s.pressure_range_pa / 2**s.pressure_bits
    q_lc = 3.0 * s.load_cell_capacity_n / 2**s.load_cell_bits  # +/- 150 % span
    q_enc = 2 * math.pi / 2**s.encoder_bits
    values = {
        # motor and drive
        "jm": params.motor_side_inertia_kg_m2,
        "tau_i": tau_i,
        "tlim": m.torque_limit_nm,
        "cog_a": m.cogging_amplitude_nm,
        "cog_n": m.cogging_periods_per_rev,
        "cog_g": m.cogging_compensation_gain,
        "cog_p": m.cogging_compensation_phase_rad,
        "fc_m": m.coulomb_friction_nm + t.input_coulomb_friction_nm,
        "b_m": m.viscous_friction_nm_s_rad,
        "thc_m": m.friction_break_away_rad,
        # transmission
        "aer": t.torque_per_pa_m3,
        "n_seg": n,
        "i_seg": i_seg,
        "r_seg": r_seg,
        "c_prox": c_p,
        "c_int": c_seg,
        "c_dist": c_d,
        "beta_prox": t.input_side_loss_s,
        "beta_int": t.hose_wall_loss_s,
        "beta_dist": t.output_side_loss_s,
        "tau_int": t.hose_wall_relaxation_s,
        "p0": t.preload_pa,
        # output side friction
        "fc_o": t.output_coulomb_friction_nm + o.bearing_coulomb_friction_nm,
        "mu_o": t.output_friction_per_nm,
        "b_o": t.output_viscous_friction_nm_s_rad,
        "thc_o": t.output_friction_break_away_rad,
        # link, load cell, what holds the tip
        "jo": o.link_inertia_kg_m2,
        "lever": o.lever_m,
        "k_lc": o.load_cell_stiffness_n_m,
        "c_lc": o.load_cell_damping_n_s_m,
        "m_tip": m_tip,
        "pinned": 1.0 if pinned else 0.0,
        "k_env": tip_stiffness_n_m,
        "c_env": tip_damping_n_s_m,
        # sensors
        "gain_a": sensor_gains[0],
        "gain_b": sensor_gains[1],
        "off_a": sensor_offsets_pa[0],
        "off_b": sensor_offsets_pa[1],
        "q_p": q_p,
        "p_range": s.pressure_range_pa,
        "q_lc": q_lc,
        "lc_cap": 1.5 * s.load_cell_capacity_n,
        "q_enc": q_enc,
        # timing
        "dt": params.sample_period_s,
        "n_sub": n_sub,
        "d_sub": d_sub,
        "n_ring": int(d_sub) // n_sub + 4,
        # derived for the substep loop
        "decay": decay,
        "decay_avg": 1.0 - tau_i / h * decay,
        "h_i": h / i_seg,
        "damp": 1.0 / (1.0 + h * r_seg / i_seg),
        "wall_e": wall_e,
        "wall_g": t.hose_wall_loss_s * (1.0 - wall_e) / c_seg,
        "cog_cp": math.cos(m.cogging_compensation_phase_rad),
        "cog_sp": math.sin(m.cogging_compensation_phase_rad),
        "inv_c_prox": 1.0 / c_p,
        "inv_c_int": 1.0 / c_seg,
        "inv_c_dist": 1.0 / c_d,
        "inv_thc_m": 1.0 / m.friction_break_away_rad,
        "inv_thc_o": 1.0 / t.output_friction_break_away_rad,
        "inv_m_tip": 0.0 if pinned else 1.0 / m_tip,
        "inv_q_p": 1.0 / q_p,
        "inv_q_lc": 1.0 / q_lc,
        "inv_q_enc": 1.0 / q_enc,
        "h": h,
        "inv_dt": 1.0 / params.sample_period_s,
        "h_jm": h / params.motor_side_inertia_kg_m2,
        "inv_jo": 1.0 / o.link_inertia_kg_m2,
    }
    p = np.array([values[name] for name in PARAM_FIELDS], dtype=float)
    return p


def _wall_substeps(n_sub: int, dt: float, w2: float, beta: float, tau: float) -> int:
    """The least substeps per sample from ``n_sub`` on at which the hose wall keeps the
    leapfrog stable on the line's stiffest segment mode (``w2`` = 4 / (I_seg C_seg), rad^2/s^2).
    A Kelvin-Voigt wall (``tau`` = 0) is an explicit damping, h beta w^2 <= 1. A standard linear
    solid's relaxation is exact; what it changes is the stiffness a substep sees, by the factor
    1 + r at most, r = beta (1 - exp(-h / tau)) / h, and only on modes with a mean inflow over
    the wall's pairs of nodes (:func:`_line`): a mode of the discrete line at the
    fraction x = sin^2(k pi / 2n) of its top frequency keeps about the fraction 1 - x of its
    mean, so its stiffness grows to x (1 + r (1 - x)) of the top mode's, which for r <= 1 is
    largest at the top mode itself (x = 1), unchanged. Above r = 1 the substep is sized for the
    full 1 + r (as an unpaired node has it). Either must keep h w inside the margin (h w <= 1.8)."""
    while True:
        h = dt / n_sub
        # the kernel's test: a relaxation that underflows over the substep (tau far below h) is
        # run as the Kelvin-Voigt wall, so it is sized as one
        if tau > 0.0 and math.exp(-h / tau) > 0.0:
            r = beta * -math.expm1(-h / tau) / h
            ok = h * h * w2 * (1.0 if r <= 1.0 else 1.0 + r) <= 1.8**2
        else:
            ok = h * beta * w2 <= 1.0
        if ok:
            return n_sub
        n_sub += 1


def initial_state(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """State at rest with zero torque, and the command ring buffer."""
    return np.zeros(state_size(int(p[P.n_seg]))), np.zeros(int(p[P.n_ring]))


def _node_walls(s: np.ndarray, n: int) -> np.ndarray:
    """Each node's hose-wall relaxation pressure from the stored states ``s`` (Pa, one per pair
    of interior nodes, at the pair's first node; see :func:`_line`)."""
    out = np.zeros(n + 1)
    for j in range(1, n):
        out[j] = s[j - (j - 1) % 2]
    return out


def state_by_name(p: np.ndarray, x: np.ndarray) -> dict:
    """The state ``x`` as a dict: the scalar fields by name, the lines' flows (m^3/s) and node
    volumes (m^3) and hose-wall states (Pa, :func:`_node_walls`) per side, and the node pressures (Pa, the end nodes' at
    rest rates)."""
    n = int(p[P.n_seg])
    qa, va, qb, vb = line_offsets(n)
    d = {name: float(x[i]) for name, i in zip(STATE_FIELDS, X, strict=False)}
    d["q_A"], d["V_A"] = x[qa : qa + n].copy(), x[va : va + n + 1].copy()
    d["q_B"], d["V_B"] = x[qb : qb + n].copy(), x[vb : vb + n + 1].copy()
    d["s_A"], d["s_B"] = x[va + n + 1 : qb].copy(), x[vb + n + 1 : vb + 2 * (n + 1)].copy()
    c = np.full(n + 1, p[P.c_int])
    c[0], c[-1] = p[P.c_prox], p[P.c_dist]
    d["p_A"] = np.maximum(0.0, p[P.p0] + d["V_A"] / c + _node_walls(d["s_A"], n))
    d["p_B"] = np.maximum(0.0, p[P.p0] + d["V_B"] / c + _node_walls(d["s_B"], n))
    return d


_SIXTH, _TWENTYFOURTH = 1.0 / 6.0, 1.0 / 24.0
# floating-point freedoms for the substep loop: contraction to fused multiply-adds,
# reassociation, reciprocals (no assumption that values are finite: a diverging run must
# still show up as inf / nan)
_FAST = {"contract", "reassoc", "arcp", "nsz"}


@njit(cache=True, nogil=True, inline="always")
def _quantize(x, q, inv_q):
    """``x`` rounded to the nearest multiple of the step ``q`` (``inv_q`` = 1 / q; q = 0: as is)."""
    return q * math.floor(x * inv_q + 0.5) if q > 0 else x


@njit(cache=True, nogil=True)
def _dahl(f, dtheta, f_c, theta_c):
    """Dahl friction after a displacement ``dtheta`` with break-away ``theta_c``
    (:func:`_dahl_step` with the reciprocal taken here)."""
    return _dahl_step(f, dtheta, f_c, 1.0 / theta_c)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _dahl_step(f, dtheta, f_c, inv_theta_c):
    """Dahl friction after a displacement ``dtheta``: elastic (stiffness f_c / theta_c) for
    small motions, Coulomb f_c after ~theta_c of sliding; integrated exactly per step
    (``inv_theta_c`` = 1 / theta_c)."""
    if f_c <= 0.0:
        return 0.0
    a = abs(dtheta) * inv_theta_c
    target = f_c if dtheta > 0.0 else -f_c
    if a < 0.02:
        # f + (target - f) (1 - exp(-a)), 1 - exp(-a) by its Taylor polynomial to a^4 (relative
        # error below a^4 / 120, < 2e-9 at a < 0.02), grouped by powers of a^2 so that the
        # friction, on the rotor's chain from one substep to the next, waits for few roundings
        a2 = a * a
        return f + (target - f) * (a - a2 * ((0.5 - a * _SIXTH) + a2 * _TWENTYFOURTH))
    return target - (target - f) * math.exp(-a)


@njit(cache=True, nogil=True, inline="always")
def load_cell_force(p, x, th_ref, w_ref):
    """Force through the load cell, N (what holds the tip pulling back on the link)."""
    b = p[P.lever]
    if p[P.pinned] > 0.0:
        y, v = b * th_ref, b * w_ref
    else:
        y, v = x[X.tip_pos], x[X.tip_vel]
    return p[P.k_lc] * (b * x[X.theta_o] - y) + p[P.c_lc] * (b * x[X.omega_o] - v)


# --- the lines, stepped in place -------------------------------------------------------------
# Each substep passes once over a line's nodes, proximal to distal: a node's volume drifts with
# the flows around it, its pressure follows, and the flow between it and the node before is
# updated from the two pressures. The flows read by a node are the old ones (each flow is
# rewritten one node later), so the pass is the two-stage update (all volumes, then all flows)
# in one sweep, reading and writing the state ``x`` through views, with no work arrays and no
# passes over the segments beyond the one. The interior nodes share one compliance and loss
# time (scalars, not arrays); the end nodes, with the cylinders' and the pistons' flows, are
# taken apart from the loop.
#
# Pressures in the pass are gauge, the preload taken off (g = p - p0, floored at -p0 where the
# absolute pressure is floored at 0): the same arithmetic on the differences the flows and the
# torques use, without the preload's rounding, and every operation odd in (state, pistons) as
# long as no node reaches the floor. Side B is driven by the pistons' opposite flows, so from a
# state where B is A negated (at rest, after any history that kept every node's |g| below p0)
# B stays A negated to the bit, and its pass can be replaced by the negation of A's
# (:func:`_step` with ``b_own`` None; :func:`_run` checks and falls back, see there): the same
# arithmetic at half the lines' work, the same values to rounding (the compiler contracts A's
# pass into fused multiply-adds a little differently without B's beside it; every way of
# stepping the twin takes the same tick, so runs still agree bit for bit). A pass of side A
# alone floors no node (a node past the floor sends the tick back anyway) and keeps the span of
# its gauge pressures, highest and lowest, for that check: two selects a node, where a flag
# and-ed per node cost twice the instructions in a pass the processor's throughput bounds. A
# NaN, which no comparison sees, shows in the flows at the tick's end: a node's NaN pressure
# makes the flow beside it NaN, and a NaN flow stays NaN (a state that is not a number mirrors
# nothing).


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _floor(g, floor, span, b_own):
    """The gauge pressure ``g`` floored at ``floor`` (= -p0, Pa), and ``span`` as it is; for side
    A alone (``b_own`` None) ``g`` as it is and ``span`` = (highest, lowest) gauge pressure so far
    widened to take ``g`` in: a node at p0 or more from the preload reaches one side's floor,
    where the sides part and the tick is taken again with both (:func:`_run`,
    :func:`_advance`), so a floor here would never count. (A NaN leaves ``span`` as it is, by
    the comparisons' rule; it does not pass unseen: :func:`_step` finds it in the flows.)"""
    if b_own is None:
        hi, lo = span
        return g, (g if g > hi else hi, g if g < lo else lo)
    return (g if g > floor else floor), span


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _node(vol, d, c, beta, inv_c):
    """A node's volume after a drift of ``c`` with the net inflow ``d`` (m^3/s), and its gauge
    pressure before the floor, (V + beta dV/dt) / C (``inv_c`` = 1 / C)."""
    v = vol + c * d
    return v, (v + beta * d) * inv_c


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _wall_node(vol, d, c, s, inv_c):
    """An interior node's volume after a drift of ``c`` with the net inflow ``d`` (m^3/s), and
    its gauge pressure before the floor, s + V / C (``s`` its hose wall's relaxation pressure, Pa)."""
    v = vol + c * d
    return v, s + v * inv_c


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _segment(q, v, j, x, g, f, p, floor, h_i, damp, span, b_own):
    """Node ``j``'s new volume ``x`` stored, its gauge pressure ``g`` floored (:func:`_floor`),
    and the flow of the segment into it updated from the pressure difference across it (``f``
    its old flow, ``p`` the pressure of the node before), friction implicit (``damp`` = 1 / (1 +
    h R / I), ``h_i`` = h / I). Returns the node's pressure and ``span``."""
    v[j] = x
    y, span = _floor(g, floor, span, b_own)
    q[j - 1] = (f + h_i * (p - y)) * damp
    return y, span


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _line(q, v, n, w_in, w_out, c, floor, h_i, damp, ends, mid, span, wall, b_own):
    """One substep of one line in place (flows ``q``, node volumes ``v``): each node's volume
    drifts by ``c`` (half a step, or a whole one where the second half of a substep and the
    first of the next see the same flows), its gauge pressure follows, floored at ``floor``
    (= -p0; side A alone, ``b_own`` None: not, :func:`_floor`), then each flow is updated from
    the pressure difference across it (:func:`_segment`). The pistons move ``w_in`` (m^3/s)
    into the proximal end and ``w_out`` out of the distal one. ``ends`` = (1/C, beta) of the
    proximal and distal nodes, ``mid`` = (1/C, beta, e, g) of the interior ones. Returns the end
    nodes' gauge pressures (Pa) and ``span``, for side A alone widened to take in every node's
    gauge pressure (:func:`_floor`).

    The interior nodes' hose wall is a standard linear solid for ``wall`` None (e > 0), else
    Kelvin-Voigt (no relaxation time: its loss beta dV/dt in the node's pressure). The standard
    linear solid's relaxation pressure s (Pa, stored after the n + 1 volumes in ``v``) adds to
    the node's pressure and relaxes towards beta (dV/dt) / C with the time constant tau,
    ds/dt = (beta (dV/dt) / C - s) / tau, taken exactly over the substep for the inflow held
    (e = exp(-h / tau), g = beta (1 - e) / C). The state is resolved on pairs of interior nodes
    (stored at the pair's first node, driven by the pair's mean inflow; a last unpaired node
    has its own): the line's low modes, which the wall damps, are smooth over two segments,
    while the segment-to-segment mode at the top of the discrete line, which sets the
    integration's stability limit, has no mean inflow over a pair, so the wall's stiffness at
    high frequencies does not lower that limit (:func:`_wall_substeps`). One line at a time:
    the nodes of a line are independent of each other within the pass already, and one line's
    values fit the processor's registers where two lines' spill."""
    ic_p, be_p, ic_d, be_d = ends
    ic_i = mid[0]
    f = q[0]
    x, g = _node(v[0], w_in - f, c, be_p, ic_p)
    v[0] = x
    p, span = _floor(g, floor, span, b_own)
    p_first = p
    if wall is None:
        e_w, g_w = mid[2], mid[3]
        m = n + 1
        g_half = 0.5 * g_w
        j = 1
        while j + 1 < n:
            # the interior pair (j, j + 1) with its wall state at m + j
            w = m + j
            g, k = q[j], q[j + 1]
            s = e_w * v[w] + g_half * (f - k)
            v[w] = s
            x, a = _wall_node(v[j], f - g, c, s, ic_i)
            u, b = _wall_node(v[j + 1], g - k, c, s, ic_i)
            y, span = _segment(q, v, j, x, a, f, p, floor, h_i, damp, span, b_own)
            p, span = _segment(q, v, j + 1, u, b, g, y, floor, h_i, damp, span, b_own)
            f = k
            j += 2
        if j < n:
            # an unpaired last interior node
            w = m + j
            g = q[j]
            s = e_w * v[w] + g_w * (f - g)
            v[w] = s
            x, a = _wall_node(v[j], f - g, c, s, ic_i)
            p, span = _segment(q, v, j, x, a, f, p, floor, h_i, damp, span, b_own)
            f = g
    else:
        be_i = mid[1]
        for j in range(1, n):
            k = q[j]
            x, g = _node(v[j], f - k, c, be_i, ic_i)
            p, span = _segment(q, v, j, x, g, f, p, floor, h_i, damp, span, b_own)
            f = k
    x, g = _node(v[n], f - w_out, c, be_d, ic_d)
    y, span = _segment(q, v, n, x, g, f, p, floor, h_i, damp, span, b_own)
    return p_first, y, span


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _lines_substep(q_a, v_a, q_b, v_b, n, w_in, w_out, c, floor, h_i, damp, ends, mid, span, wall, b_own):
    """One substep of both lines (:func:`_line`, with the hose wall ``wall``): side A with the
    pistons' flows ``w_in``, ``w_out``, side B with their opposites; with ``b_own`` None side B
    is not stepped and its pressures are A's negated. Returns the gauge pressures (Pa) at the
    proximal and distal nodes of A and B, and ``span``, for side A alone widened to take in all
    of A's gauge pressures (:func:`_floor`; for :func:`_step`'s check that B still mirrors A)."""
    pa0, pan, span = _line(q_a, v_a, n, w_in, w_out, c, floor, h_i, damp, ends, mid, span, wall, b_own)
    if b_own is None:
        return pa0, -pa0, pan, -pan, span
    pb0, pbn, _ = _line(q_b, v_b, n, -w_in, -w_out, c, floor, h_i, damp, ends, mid, span, wall, b_own)
    return pa0, pb0, pan, pbn, span


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _drift(q, vol, n, w_in, w_out, hh):
    """One line's volumes' half step with its flows as they are (pistons ``w_in``, ``w_out``)."""
    vol[0] += hh * (w_in - q[0])
    for j in range(1, n):
        vol[j] += hh * (q[j - 1] - q[j])
    vol[n] += hh * (q[n - 1] - w_out)


@njit(cache=True, nogil=True, inline="always")
def _mirrored(q_a, v_a, q_b, v_b):
    """Whether side B's flows, volumes and wall states are side A's negated (values, so a zero
    of either sign matches)."""
    same = True
    for j in range(q_a.size):
        same &= q_b[j] == -q_a[j]
    for j in range(v_a.size):
        same &= v_b[j] == -v_a[j]
    return same


@njit(cache=True, nogil=True, inline="always")
def _mirror(q_a, v_a, q_b, v_b):
    """Write side A's flows, volumes and wall states, negated, as side B's."""
    for j in range(q_a.size):
        q_b[j] = -q_a[j]
    for j in range(v_a.size):
        v_b[j] = -v_a[j]


@njit(cache=True, nogil=True)
def _line_views(x, n):
    """Views of ``x``'s flows and volumes of side A, then of side B (see :func:`line_offsets`);
    each volumes' view holds the n + 1 node volumes, then the nodes' wall states."""
    qa = N_SCALAR_STATE
    va = qa + n
    qb = va + 2 * (n + 1)
    vb = qb + n
    return x[qa:va], x[va:qb], x[qb:vb], x[vb : vb + 2 * (n + 1)]


@njit(cache=True, nogil=True)
def distal_pressures(p, x):
    """Pressures at the two distal nodes (the sensors' place), Pa."""
    q_a, v_a, q_b, v_b = _line_views(x, int(p[P.n_seg]))
    return _distal(p, q_a, v_a, q_b, v_b, x[X.omega_o], False)


@njit(cache=True, nogil=True, inline="always")
def _distal(p, q_a, v_a, q_b, v_b, omega_o, mirror):
    """:func:`distal_pressures` from the lines' views; with ``mirror`` side B's state is taken
    as side A's negated (:func:`_run`: B's own is not kept up to date then)."""
    n = q_a.size
    w_out = p[P.aer] * omega_o
    beta, inv_c, p0 = p[P.beta_dist], p[P.inv_c_dist], p[P.p0]
    d_a = q_a[n - 1] - w_out
    if mirror:
        v_bn, d_b = -v_a[n], -d_a
    else:
        v_bn, d_b = v_b[n], q_b[n - 1] + w_out
    pa = p0 + (v_a[n] + beta * d_a) * inv_c
    pb = p0 + (v_bn + beta * d_b) * inv_c
    return max(pa, 0.0), max(pb, 0.0)


@njit(cache=True, nogil=True, inline="always")
def _delayed_commands(ring, tick, d_sub, nsub):
    """The command the drive sees over one sample: the delayed staircase switches at most
    once, from u0 to u1, at substep count ``edge``; returns (a0, u0, u1, edge) with a0 the
    first substep's delayed position. (Ring positions by float arithmetic, exact for these
    integers, instead of an integer division per sample.)"""
    nring = float(ring.size)
    a0 = tick - d_sub
    i0 = math.floor(a0 / nsub)
    edge = (i0 + 1) * nsub
    if i0 >= 0:
        j0 = i0 - nring * math.floor(i0 / nring)
        j1 = j0 + 1.0
        if j1 >= nring:
            j1 = 0.0
        return a0, ring[int(j0)], ring[int(j1)], edge
    if i0 == -1.0:
        return a0, 0.0, ring[0], edge
    return a0, 0.0, 0.0, edge


@njit(cache=True, nogil=True, inline="always")
def _substep_command(a, u0, u1, edge):
    """The staircase averaged over the substep [a, a + 1) (so the delay is not rounded to
    the substep)."""
    if a + 1.0 <= edge:
        return u0
    if a >= edge:
        return u1
    frac = a + 1.0 - edge
    return (1.0 - frac) * u0 + frac * u1


@njit(cache=True, nogil=True, inline="always")
def _cogging_phase(p, x):
    """sin and cos of the cogging's phase n theta_m at the motor's angle in ``x``."""
    a = p[P.cog_n] * x[X.theta_m]
    return math.sin(a), math.cos(a)


def advance(p, x, ring, th_ref0, th_ref1):
    """Integrate one sample period. The command for each substep comes from ``ring`` with the
    command-path delay; the reference tip angle moves linearly from th_ref0 to th_ref1."""
    _advance(p, x, ring, th_ref0, th_ref1, _wall(p))


@njit(cache=True, nogil=True)
def _advance(p, x, ring, th_ref0, th_ref1, wall):
    """:func:`advance` for the hose wall ``wall`` (:func:`_wall`): the tick :func:`_run` takes
    (side A alone while B mirrors it)."""
    n = int(p[P.n_seg])
    q_a, v_a, q_b, v_b = _line_views(x, n)
    if _mirrored(q_a, v_a, q_b, v_b):
        s_cog, c_cog = _cogging_phase(p, x)
        saved = _undo_buffer(q_a, v_a)
        if _mirrored_step(p, x, ring, th_ref0, th_ref1, q_a, v_a, q_b, v_b, s_cog, c_cog, wall, saved):
            _mirror(q_a, v_a, q_b, v_b)
            return
        _part(x, saved, q_a, v_a, q_b, v_b)
    _step_both(p, x, ring, th_ref0, th_ref1, wall)


@njit(cache=True, nogil=True)
def _step_both(p, x, ring, th_ref0, th_ref1, wall):
    """One tick with both sides stepped (:func:`_step` with ``b_own``)."""
    q_a, v_a, q_b, v_b = _line_views(x, int(p[P.n_seg]))
    s_cog, c_cog = _cogging_phase(p, x)
    _step(p, x, ring, th_ref0, th_ref1, q_a, v_a, q_b, v_b, s_cog, c_cog, wall, True)


@njit(cache=True, nogil=True, inline="always")
def _mirrored_step(p, x, ring, th0, th1, q_a, v_a, q_b, v_b, s_cog, c_cog, wall, saved):
    """One tick of side A alone (:func:`_step` with ``b_own`` None), side B's state being A's
    negated, the state before it (the scalar state and side A's line, which lie first in ``x``)
    saved in ``saved``. Returns whether B still mirrors A after it (B's own state not written);
    False if a node of A reached a magnitude of the preload (one side's floor: the sides part)
    or is not a number, and then the caller puts the tick back (:func:`_part`) for it to be
    taken with both sides (:func:`_step_both`, or :func:`_run`'s loop with both): outside the
    loop of ticks, whose body carries no code for a parting but a branch."""
    for i in range(saved.size):
        saved[i] = x[i]
    return _step(p, x, ring, th0, th1, q_a, v_a, q_b, v_b, s_cog, c_cog, wall, None)


@njit(cache=True, nogil=True, inline="always")
def _undo_buffer(q_a, v_a):
    """Room for what a tick of side A alone changes, to put it back (:func:`_mirrored_step`,
    :func:`_part`): the scalar state and side A's line (``q_a``, ``v_a``), which lie first in x."""
    return np.empty(N_SCALAR_STATE + q_a.size + v_a.size)


@njit(cache=True, nogil=True)
def _part(x, saved, q_a, v_a, q_b, v_b):
    """Undo a tick of side A alone that parted the sides (:func:`_mirrored_step`): the state put
    back from ``saved`` and side B written as A negated."""
    for i in range(saved.size):
        x[i] = saved[i]
    _mirror(q_a, v_a, q_b, v_b)


def _wall(p):
    """The kind of hose wall ``p`` describes, as the type numba compiles the kernel for: None
    for a standard linear solid (relaxation over a substep e = exp(-h / tau) > 0; the paper
    bench's, the one whose specialisation carries no other wall's code), True for a
    Kelvin-Voigt wall."""
    return None if p.item(_WALL_E) > 0.0 else True


_WALL_E = P.wall_e


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST, forceinline=True)
def _step(p, x, ring, th_ref0, th_ref1, q_a, v_a, q_b, v_b, s_cog, c_cog, wall, b_own):
    """One sample period (:func:`advance`) with the lines' views of ``x`` given (made once per
    run, not per tick): drift-kick-drift per substep (half a step of positions and volumes with
    the current velocities and flows, a full step of velocities and flows with the forces there,
    half a step of positions and volumes with the new ones; a volume's second half is taken with
    the next substep's first, see :func:`_lines_substep`; the sample's last half step is taken
    at its end, so that a run and its ticks one by one compute the same bits). Inlined
    into its callers by the compiler (``forceinline``: its floating-point freedoms stay its own),
    so that a tick passes no array structures through a call. ``wall`` (:func:`_wall`) is None
    for a standard-linear-solid hose wall (the paper bench's), else True (Kelvin-Voigt): numba
    compiles each kind as its own specialisation, and where the argument is None (numba prunes
    a branch on ``is None`` only for an argument that is None) the other's line pass is not
    compiled at all; and so for ``b_own``: None steps side A alone, B taken as A negated
    (:func:`_lines_substep`; B's state is left as it was), True both sides.
    Returns whether every gauge node pressure of side A stayed below the preload's magnitude
    over the sample's substeps (where one reaches it, or is not a number, B no longer mirrors A)
    and no flow of A is a NaN at the tick's end (which a NaN pressure leaves, :func:`_floor`;
    flows infinite in both signs make their sum NaN too, and the sides part, which is always
    exact); True with both sides."""
    nsub = int(p[P.n_sub])
    h = p[P.h]
    hh = 0.5 * h
    inv_nsub = 1.0 / nsub
    n = int(p[P.n_seg])
    aer, b = p[P.aer], p[P.lever]
    decay, decay_avg = p[P.decay], p[P.decay_avg]
    pinned = p[P.pinned] > 0.0
    k_lc, c_lc, k_env, c_env = p[P.k_lc], p[P.c_lc], p[P.k_env], p[P.c_env]
    w_ref = (th_ref1 - th_ref0) * p[P.inv_dt]
    floor, h_i, damp = -p[P.p0], p[P.h_i], p[P.damp]
    ends = (p[P.inv_c_prox], p[P.beta_prox], p[P.inv_c_dist], p[P.beta_dist])
    mid = (p[P.inv_c_int], p[P.beta_int], p[P.wall_e], p[P.wall_g])
    cog_a, cog_n, cog_g = p[P.cog_a], p[P.cog_n], p[P.cog_g]
    lim, b_m, b_o = p[P.tlim], p[P.b_m], p[P.b_o]
    fc_m, fc_o0, mu_o = p[P.fc_m], p[P.fc_o], p[P.mu_o]
    inv_mt, h_jm, inv_jo = p[P.inv_m_tip], p[P.h_jm], p[P.inv_jo]
    # the Dahl updates take the velocity for the displacement and h / theta_c for 1 / theta_c
    # (the same a = |h w| / theta_c, one product fewer between two substeps)
    hth_m, hth_o = h * p[P.inv_thc_m], h * p[P.inv_thc_o]
    # the scalar state in locals for the substeps (stored back at the end)
    th_m, w_m, tq_m, fr_m = x[X.theta_m], x[X.omega_m], x[X.torque_m], x[X.fric_m]
    th_o, w_o, ac_o, fr_o = x[X.theta_o], x[X.omega_o], x[X.accel_o], x[X.fric_o]
    tip_p, tip_v, tick = x[X.tip_pos], x[X.tip_vel], x[X.tick]
    # cogging and its compensation: sin(n theta) once per sample, then its first-order
    # expansion in the angle travelled (the motor turns far less than a cogging period per ms)
    th0 = th_m
    s_cmp = cog_g * cog_a * (s_cog * p[P.cog_cp] + c_cog * p[P.cog_sp])
    c_cmp = cog_g * cog_a * (c_cog * p[P.cog_cp] - s_cog * p[P.cog_sp])
    a0, u0, u1, edge = _delayed_commands(ring, tick, p[P.d_sub], nsub)
    c = hh  # the volumes' first drift of the sample is a half step, later ones a whole
    span = (0.0, 0.0)  # side A alone: its highest and lowest gauge node pressures, Pa
    for i in range(nsub):
        u = _substep_command(a0 + i, u0, u1, edge)
        th_ref = th_ref0 + (th_ref1 - th_ref0) * ((i + 0.5) * inv_nsub)
        wm, wo = w_m, w_o
        th_m += hh * wm
        th_o += hh * wo
        if not pinned:
            tip_p += hh * tip_v
        pa0, pb0, pan, pbn, span = _lines_substep(
            q_a, v_a, q_b, v_b, n, aer * wm, aer * wo, c, floor, h_i, damp, ends, mid, span, wall, b_own
        )
        c = h
        # motor: drive current loop on command + cogging compensation, saturated; the current
        # loop's exact response over the substep, its average drives the rotor
        dth = cog_n * (th_m - th0)
        cmd = min(max(u - (s_cmp + c_cmp * dth), -lim), lim)
        tm_avg = tq_m + (cmd - tq_m) * decay_avg
        tq_m += (cmd - tq_m) * decay
        cog = cog_a * (s_cog + c_cog * dth)
        w_m += h_jm * (tm_avg + cog - aer * (pa0 - pb0) - b_m * wm - fr_m)
        # output pulley + link against the load cell; what holds the tip behind it
        t_dist = aer * (pan - pbn)
        if pinned:
            y, v = b * th_ref, b * w_ref
        else:
            y, v = tip_p, tip_v
        f_lc = k_lc * (b * th_o - y) + c_lc * (b * wo - v)
        ac_o = (t_dist - b_o * wo - b * f_lc - fr_o) * inv_jo
        w_o += h * ac_o
        if not pinned:
            tip_v += h * (f_lc - k_env * (y - b * th_ref) - c_env * (v - b * w_ref)) * inv_mt
            tip_p += hh * tip_v
        fr_m = _dahl_step(fr_m, w_m, fc_m, hth_m)
        fr_o = _dahl_step(fr_o, w_o, fc_o0 + mu_o * abs(t_dist), hth_o)
        # the second half step of positions with the new velocities
        th_m += hh * w_m
        th_o += hh * w_o
        tick += 1.0
    # the volumes' last half step, with the last velocities
    _drift(q_a, v_a, n, aer * w_m, aer * w_o, hh)
    if b_own is not None:
        _drift(q_b, v_b, n, -aer * w_m, -aer * w_o, hh)
    x[X.theta_m], x[X.omega_m], x[X.torque_m], x[X.fric_m] = th_m, w_m, tq_m, fr_m
    x[X.theta_o], x[X.omega_o], x[X.accel_o], x[X.fric_o] = th_o, w_o, ac_o, fr_o
    x[X.tip_pos], x[X.tip_vel], x[X.tick] = tip_p, tip_v, tick
    if b_own is not None:
        return True
    # side A alone: every node's |g| below p0, and no flow NaN (a sum of them is NaN then; or
    # with flows of both infinite signs, after pressures the span has seen already)
    q_sum = 0.0
    for j in range(n):
        q_sum += q_a[j]
    return span[0] < -floor and span[1] > floor and q_sum == q_sum


@njit(cache=True, nogil=True, inline="always")
def _measure(p, x, pa, pb, th_ref, w_ref, n_a, n_b, n_f):
    """The sensors' readings and the true values, as a tuple in :data:`CHANNELS` order from
    T_p on (T_d is the command, not a reading); ``pa``, ``pb`` the distal pressures, Pa."""
    rng = p[P.p_range]
    ma = _quantize(p[P.gain_a] * pa + p[P.off_a] + n_a, p[P.q_p], p[P.inv_q_p])
    mb = _quantize(p[P.gain_b] * pb + p[P.off_b] + n_b, p[P.q_p], p[P.inv_q_p])
    ma = min(max(ma, 0.0), rng)
    mb = min(max(mb, 0.0), rng)
    f = load_cell_force(p, x, th_ref, w_ref)
    cap = p[P.lc_cap]
    fm = _quantize(f + n_f, p[P.q_lc], p[P.inv_q_lc])
    fm = min(max(fm, -cap), cap)
    b = p[P.lever]
    aer = p[P.aer]
    return (
        aer * (ma - mb),
        b * fm,
        ma,
        mb,
        _quantize(x[X.theta_m], p[P.q_enc], p[P.inv_q_enc]),
        aer * (pa - pb),
        x[X.theta_o],
        b * f,
        x[X.torque_m],
    )


@njit(cache=True, nogil=True)
def sense(p, x, th_ref, w_ref, noise, out):
    """Sample the sensors into ``out`` (T_p, T_o in Nm, p_A, p_B in Pa, theta_m in rad; true
    values too). ``noise`` holds the sensors' noise for (p_A, p_B, F_o) in Pa, Pa, N."""
    pa, pb = distal_pressures(p, x)
    m = _measure(p, x, pa, pb, th_ref, w_ref, noise[0], noise[1], noise[2])
    out[C_TP], out[C_TO], out[C_PA], out[C_PB], out[C_THM] = m[0], m[1], m[2], m[3], m[4]
    out[C_TP_TRUE], out[C_THO], out[C_TO_TRUE], out[C_TM] = m[5], m[6], m[7], m[8]


_NOISE_BLOCK = 256  # ticks of noise drawn at a time by run_drawing


@njit(cache=True, nogil=True, error_model="numpy")
def _run(
    p,
    x,
    ring,
    k0,
    k_first,
    k_taken,
    commands,
    setpoint,
    theta_ref,
    noise,
    rng,
    noise_std,
    closed_loop,
    ctl,
    log,
    block,
    i_block,
    wall,
    b_own,
):
    """The loop of :func:`run` (``rng`` None: the noise from ``noise[k]``) and of
    :func:`run_drawing` (the noise drawn from ``rng`` into ``block``, ``i_block`` of them used,
    and scaled by ``noise_std``) from tick ``k_first`` on, the ticks up to ``k_taken`` measured
    and commanded already; numba compiles each as its own specialization, the other branch
    pruned where the argument is None, and so for the hose wall ``wall`` (:func:`_wall`, see
    :func:`_step`) and for ``b_own``. Per tick: measure, log, the command (``commands[k]``
    open loop, else the kernel's), store it in the ring, step the plant. The tick is written
    out here rather than called: an inlined function's array arguments would be
    reference-counted (atomically) on every tick.

    ``b_own`` True steps both sides. None takes side B's state as A's negated and steps A
    alone (:func:`_mirrored_step`), at half the lines' work: at once returns if B's state is
    not A's negated; else runs until the sides part and returns with that tick's step undone
    (its measurement and command stand), or to the end, where B's state is written out.
    Returns the next tick to step, the last one measured and ``i_block``: where the loop with
    both sides goes on from."""
    n = int(p[P.n_seg])
    q_a, v_a, q_b, v_b = _line_views(x, n)
    n_ticks = commands.size
    if b_own is None and not _mirrored(q_a, v_a, q_b, v_b):
        return k_first, k_taken, i_block
    saved = _undo_buffer(q_a, v_a) if b_own is None else np.empty(0)
    n_ring = ring.size
    head = (k0 + k_taken + 1) % n_ring  # where the ring stores the next command
    s_a, s_b, s_f = noise_std[0], noise_std[1], noise_std[2]
    dt = p[P.dt]
    for k in range(k_first, n_ticks):
        th0, th1 = theta_ref[k], theta_ref[k + 1]
        if k > k_taken:
            # the draws of a block of ticks at a time, in the order of rng.standard_normal((n, 3)):
            # a tight loop of calls, apart from the tick's, which keeps its values in registers
            if rng is None:
                n_a, n_b, n_f = noise[k, 0], noise[k, 1], noise[k, 2]
            else:
                if i_block == _NOISE_BLOCK:
                    for i in range(min(_NOISE_BLOCK, n_ticks - k)):
                        block[i, 0] = rng.standard_normal()
                        block[i, 1] = rng.standard_normal()
                        block[i, 2] = rng.standard_normal()
                    i_block = 0
                n_a = block[i_block, 0] * s_a
                n_b = block[i_block, 1] * s_b
                n_f = block[i_block, 2] * s_f
                i_block += 1
            pa, pb = _distal(p, q_a, v_a, q_b, v_b, x[X.omega_o], b_own is None)
            m = _measure(p, x, pa, pb, th0, (th1 - th0) / dt, n_a, n_b, n_f)
            log[k, C_TP], log[k, C_TO], log[k, C_PA], log[k, C_PB], log[k, C_THM] = m[0], m[1], m[2], m[3], m[4]
            log[k, C_TP_TRUE], log[k, C_THO], log[k, C_TO_TRUE], log[k, C_TM] = m[5], m[6], m[7], m[8]
            u = ctl_kernel.step(ctl, setpoint[k], m[0]) if closed_loop else commands[k]
            log[k, C_TD] = u
            ring[head] = u
            head = head + 1 if head + 1 < n_ring else 0
        s_cog, c_cog = _cogging_phase(p, x)
        if b_own is None:
            if not _mirrored_step(p, x, ring, th0, th1, q_a, v_a, q_b, v_b, s_cog, c_cog, wall, saved):
                _part(x, saved, q_a, v_a, q_b, v_b)
                return k, k, i_block
        else:
            _step(p, x, ring, th0, th1, q_a, v_a, q_b, v_b, s_cog, c_cog, wall, True)
    if b_own is None:
        _mirror(q_a, v_a, q_b, v_b)
    return n_ticks, n_ticks - 1, i_block


def _loop(p, x, ring, k0, commands, setpoint, theta_ref, noise, rng, noise_std, closed_loop, ctl, log):
    """:func:`_run` while side B mirrors A, then with both sides from the tick where they part
    (if they do, or never did), the noise block carried over."""
    wall = _wall(p)
    block = np.empty((_NOISE_BLOCK if rng is not None else 0, 3))
    args = (commands, setpoint, theta_ref, noise, rng, noise_std, closed_loop, ctl, log, block)
    k, k_taken, i_block = _run(p, x, ring, k0, 0, -1, *args, _NOISE_BLOCK, wall, None)
    if k < commands.size:
        _run(p, x, ring, k0, k, k_taken, *args, i_block, wall, True)


def run(p, x, ring, k0, commands, setpoint, theta_ref, noise, closed_loop, ctl, log):
    """Run ``commands.size`` ticks. Open loop: T_d = commands[k]. Closed loop: T_d from the
    controller kernel ``ctl`` on (setpoint[k], measured T_p). Writes ``log[k, channel]``.
    ``theta_ref`` has one more sample than the run (tip reference angle at each tick edge);
    ``noise[k]`` holds the sensors' noise of tick k for (p_A, p_B, F_o) in Pa, Pa, N.

    A Python function over the compiled loop :func:`_run`: a compiled wrapper would be compiled
    again, with the whole loop inlined into it, for every layout of the arrays it is given."""
    _loop(p, x, ring, k0, commands, setpoint, theta_ref, noise, None, np.ones(3), closed_loop, ctl, log)


def run_drawing(p, x, ring, k0, commands, setpoint, theta_ref, rng, noise_std, closed_loop, ctl, log):
    """:func:`run` with the sensors' noise drawn inside the loop from the NumPy Generator
    ``rng`` (numba's support of ``Generator.standard_normal``, which advances ``rng`` itself),
    a block of ticks at a time: standard normals for (p_A, p_B, F_o), in that order, times
    ``noise_std`` (Pa, Pa, N). The same numbers as ``rng.standard_normal((n, 3)) * noise_std``
    handed to :func:`run`, without the (n, 3) array, and ``rng`` left where that bulk draw
    leaves it."""
    _loop(p, x, ring, k0, commands, setpoint, theta_ref, np.zeros((0, 3)), rng, noise_std, closed_loop, ctl, log)


def settle(p: np.ndarray, x: np.ndarray, ring: np.ndarray, command: float, n_samples: int) -> int:
    """Run ``n_samples`` open-loop ticks at a constant ``command`` (Nm) with ideal sensors and
    the tip at rest, discarding the log: how every experiment brings the bench to the
    equilibrium of a bias before it starts logging. Returns the ticks run (the ring position
    of the next tick)."""
    n = int(n_samples)
    if n > 0:
        run(
            p,
            x,
            ring,
            0,
            np.full(n, float(command)),
            np.zeros(n),
            np.zeros(n + 1),
            np.zeros((n, 3)),
            False,
            np.zeros(1),
            np.zeros((n, N_CHANNELS)),
        )
    return max(n, 0)
