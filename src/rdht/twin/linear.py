"""The twin's physics linearised about rest: a state-space model built from the same packed
parameters as the compiled kernel, for modal analysis (how many line segments are enough),
frequency responses without simulation, and the delay budget.

Linearisation: small motions around the preload, the two sides antisymmetric (side B mirrors
side A, so one line with the pistons acting twice stands for both), no pressure floor, the
Dahl friction in its elastic (pre-sliding) regime, a spring f_c / theta_c, no cogging. Input: the desired motor
torque T_d (through the drive's current loop); outputs: T_p (distal pressures, true) and T_o
(load cell, true).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import physics
from .params import TwinParams

P = physics.P


@dataclass(frozen=True)
class LinearModel:
    """dx/dt = a x + b u, y = c x; outputs (T_p, T_o); ``delay_s`` of the command path."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    delay_s: float
    sample_period_s: float

    def frequency_response(self, freq_hz, output: str = "T_p", delay: bool = True, hold: bool = True) -> np.ndarray:
        """H(j 2 pi f) from T_d to ``output``; ``delay`` adds the command-path delay, ``hold``
        the 1 kHz zero-order hold of the command (what a sampled log's FRF contains)."""
        f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
        row = {"T_p": 0, "T_o": 1}[output]
        n = self.a.shape[0]
        eye = np.eye(n)
        h = np.array([self.c[row] @ np.linalg.solve(2j * math.pi * fi * eye - self.a, self.b) for fi in f])
        s = 2j * math.pi * f
        if delay:
            h = h * np.exp(-s * self.delay_s)
        if hold:
            t = self.sample_period_s
            with np.errstate(invalid="ignore", divide="ignore"):
                zoh = np.where(f > 0, (1.0 - np.exp(-s * t)) / (s * t), 1.0)
            h = h * zoh
        return h

    def modes(self) -> tuple[np.ndarray, np.ndarray]:
        """Natural frequencies (Hz, ascending) and damping ratios of the oscillatory modes."""
        lam = np.linalg.eigvals(self.a)
        lam = lam[lam.imag > 1e-9]
        wn = np.abs(lam)
        order = np.argsort(wn)
        return wn[order] / (2 * math.pi), -lam.real[order] / wn[order]


def wall_groups(n: int) -> np.ndarray:
    """Which nodes of a line of ``n`` segments share a hose-wall state: a 0/1 matrix, one row per
    state (pairs of interior nodes, a last unpaired one alone), one column per node."""
    starts = list(range(1, n, 2))
    g = np.zeros((len(starts), n + 1))
    for k, j in enumerate(starts):
        g[k, j : min(j + 2, n)] = 1.0
    return g


def _derivative(p: np.ndarray, z: np.ndarray, u: float, groups: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Time derivative of the linear state z and the outputs (T_p, T_o) at z; ``groups`` is
    :func:`wall_groups` for a standard-linear-solid wall (tau > 0), else None."""
    n = int(p[P.n_seg])
    pinned = p[P.pinned] > 0.0
    i_thm, i_wm, i_tm = 0, 1, 2
    i_q = 3
    i_v = i_q + n
    i_tho = i_v + n + 1
    i_wo = i_tho + 1
    i_y = i_wo + 1
    i_vy = i_y + 1
    # then the interior nodes' wall states, a standard linear solid's (tau > 0)
    i_s = i_wo + 1 if pinned else i_vy + 1
    aer, b = p[P.aer], p[P.lever]
    wm, wo = z[i_wm], z[i_wo]
    q = z[i_q : i_q + n]
    v = z[i_v : i_v + n + 1]
    inflow = np.empty(n + 1)
    inflow[0] = aer * wm - q[0]
    inflow[1:n] = q[:-1] - q[1:]
    inflow[n] = q[-1] - aer * wo
    c = np.full(n + 1, p[P.c_int])
    c[0], c[n] = p[P.c_prox], p[P.c_dist]
    beta = np.full(n + 1, p[P.beta_int])
    beta[0], beta[n] = p[P.beta_prox], p[P.beta_dist]
    # the hose wall: Kelvin-Voigt (tau = 0), or a standard linear solid whose relaxation
    # (physics._line) is one state per pair of interior nodes,
    # ds/dt = (beta mean(dV/dt) - s) / tau, with p = (V + s) / C at both
    tau = p[P.tau_int]
    wall = beta * inflow
    if groups is not None:
        mean_inflow = groups @ inflow / groups.sum(axis=1)
        wall[1:n] = groups[:, 1:n].T @ z[i_s : i_s + groups.shape[0]]
    pr = (v + wall) / c
    y_tip, v_tip = (0.0, 0.0) if pinned else (z[i_y], z[i_vy])
    f_lc = p[P.k_lc] * (b * z[i_tho] - y_tip) + p[P.c_lc] * (b * wo - v_tip)
    d = np.zeros_like(z)
    d[i_thm] = wm
    k_fm = p[P.fc_m] / p[P.thc_m]  # Dahl friction, pre-sliding
    k_fo = p[P.fc_o] / p[P.thc_o]
    d[i_wm] = (z[i_tm] - 2 * aer * pr[0] - p[P.b_m] * wm - k_fm * z[i_thm]) / p[P.jm]
    d[i_tm] = (u - z[i_tm]) / p[P.tau_i]
    d[i_q : i_q + n] = (pr[:-1] - pr[1:] - p[P.r_seg] * q) / p[P.i_seg]
    d[i_v : i_v + n + 1] = inflow
    d[i_tho] = wo
    d[i_wo] = (2 * aer * pr[n] - p[P.b_o] * wo - b * f_lc - k_fo * z[i_tho]) / p[P.jo]
    if not pinned:
        d[i_y] = v_tip
        d[i_vy] = (f_lc - p[P.k_env] * y_tip - p[P.c_env] * v_tip) / p[P.m_tip]
    if groups is not None:
        d[i_s : i_s + groups.shape[0]] = (beta[1] * mean_inflow - z[i_s : i_s + groups.shape[0]]) / tau
    return d, np.array([2 * aer * pr[n], b * f_lc])


def linear_model(
    params: TwinParams, tip_mass_kg: float = math.inf, tip_damping_n_s_m: float = 0.0, tip_stiffness_n_m: float = 0.0
) -> LinearModel:
    """The linearised twin for what holds the tip (default: clamped, as :func:`physics.pack`)."""
    p = physics.pack(params, tip_mass_kg, tip_damping_n_s_m, tip_stiffness_n_m)
    n = int(p[P.n_seg])
    groups = wall_groups(n) if p[P.tau_int] > 0 else None  # formed once for every column
    n_wall = 0 if groups is None else groups.shape[0]
    nx = 3 + (2 * n + 1) + 2 + (0 if p[P.pinned] > 0 else 2) + n_wall
    a = np.zeros((nx, nx))
    c = np.zeros((2, nx))
    for i in range(nx):
        e = np.zeros(nx)
        e[i] = 1.0
        a[:, i], c[:, i] = _derivative(p, e, 0.0, groups)
    bvec, _ = _derivative(p, np.zeros(nx), 1.0, groups)
    return LinearModel(a, bvec, c, params.transmission.command_delay_s, params.sample_period_s)


def condition_model(params: TwinParams, condition) -> LinearModel:
    """:func:`linear_model` for a bench :class:`~rdht.twin.bench.OutputCondition`."""
    return linear_model(params, condition.mass_kg, condition.damping_n_s_m, condition.stiffness_n_m)
