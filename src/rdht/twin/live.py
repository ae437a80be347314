"""The twin one sample at a time, as a bench device sees it: at each tick it samples its
sensors and then holds the command it was given for the next sample period.

Built on the compiled physics of :mod:`.physics` (``pack``, ``initial_state``, ``advance``,
``sense``) exactly the way :meth:`.bench.Bench.run` drives them, with the same seeded sensor
errors and noise stream, so ``tick(c[k])`` for k = 0, 1, ... reproduces
``Bench(params, seed).run(condition, commands=c)`` sample for sample. Used by ``rdht run
--io twin`` and the bench emulator ``rdht serve-twin``.
"""

from __future__ import annotations

import math

import numpy as np

from rdht._validate import InputError

from . import physics
from .bench import OutputCondition, clamped
from .params import TwinParams, paper_bench

_NOISE_BLOCK = 1024


class LiveTwin:
    """A per-sample digital twin.

    Parameters
    ----------
    params : TwinParams, optional
        Default: :func:`rdht.twin.params.paper_bench` (1.5 m hose).
    condition : OutputCondition, optional
        What the link tip is attached to (default: clamped, the identification set-up).
    seed : int
        Seeds the sensors' static errors and noise, as :class:`.bench.Bench` does.
    noise : bool
        False gives ideal sensors.
    settle_s : float
        Time the twin settles at zero command before the first tick, s (as ``Bench.run``).
    """

    def __init__(
        self,
        params: TwinParams | None = None,
        condition: OutputCondition | None = None,
        seed: int = 0,
        noise: bool = True,
        settle_s: float = 1.0,
    ) -> None:
        self.params = params or paper_bench()
        self.condition = condition or clamped(self.params)
        self.noise = bool(noise)
        if not (settle_s >= 0 and math.isfinite(settle_s)):
            raise InputError(f"settle_s must be a finite number >= 0, got {settle_s!r}")
        self._rng = np.random.default_rng(int(seed))
        s = self.params.sensors
        if self.noise:  # the same draws, in the same order, as Bench.__init__
            gains = tuple(1.0 + self._rng.uniform(-s.pressure_gain_error, s.pressure_gain_error, 2))
            offsets = tuple(self._rng.uniform(-s.pressure_offset_pa, s.pressure_offset_pa, 2))
        else:
            gains, offsets = (1.0, 1.0), (0.0, 0.0)
        c = self.condition
        self._p = physics.pack(self.params, c.mass_kg, c.damping_n_s_m, c.stiffness_n_m, gains, offsets)
        self._x, self._ring = physics.initial_state(self._p)
        self._nring = self._ring.size
        self._out = np.zeros(physics.N_CHANNELS)
        self._scale = np.array([s.pressure_noise_pa, s.pressure_noise_pa, s.load_cell_noise_n])
        self._z = np.zeros((_NOISE_BLOCK, 3))
        self._zi = _NOISE_BLOCK if self.noise else -1  # -1: never refill (zeros)
        self._amp = c.motion_amplitude_rad
        self._w = 2 * math.pi * c.motion_freq_hz
        self.dt = self.params.sample_period_s
        self._k0 = physics.settle(self._p, self._x, self._ring, 0.0, round(settle_s / self.dt))  # ring index of tick 0
        self.k = 0  # ticks since the start
        # load the compiled sense/advance now (on scratch copies), not in the first real tick
        x, ring = self._x.copy(), self._ring.copy()
        physics.sense(self._p, x, 0.0, 0.0, self._z[0].copy(), self._out.copy())
        physics.advance(self._p, x, ring, 0.0, 0.0)

    def _noise_row(self) -> np.ndarray:
        if self._zi < 0:
            return self._z[0]
        if self._zi >= _NOISE_BLOCK:
            self._rng.standard_normal(out=self._z)  # in place: the stream Bench draws at once
            self._z *= self._scale
            self._zi = 0
        row = self._z[self._zi]
        self._zi += 1
        return row

    def tick(self, command_nm: float) -> tuple[float, float]:
        """Sample the sensors at the current tick, then hold ``command_nm`` (Nm) for one
        sample period. Returns the measured (T_p, T_o) of the tick, Nm."""
        k = self.k
        if self._amp != 0.0:
            th0 = self._amp * math.sin(self._w * k * self.dt)
            th1 = self._amp * math.sin(self._w * (k + 1) * self.dt)
        else:
            th0 = th1 = 0.0
        out = self._out
        physics.sense(self._p, self._x, th0, (th1 - th0) / self.dt, self._noise_row(), out)
        self._ring[(self._k0 + k) % self._nring] = command_nm
        physics.advance(self._p, self._x, self._ring, th0, th1)
        self.k = k + 1
        return out[physics.C_TP], out[physics.C_TO]

    @property
    def channels(self) -> dict[str, float]:
        """All channels sensed at the last tick (SI: Nm, Pa, rad)."""
        return {name: float(self._out[i]) for i, name in enumerate(physics.CHANNELS) if name != "T_d"}
