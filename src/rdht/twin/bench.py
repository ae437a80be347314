"""The virtual bench: experiments on the twin through the same 1 kHz tick a controller sees.

Output conditions (what holds the link tip, behind the load cell, as on the bench):
- :func:`clamped`: the load cell fixed to ground (identification and setpoint tests);
- :func:`free_link`: the handle alone;
- :func:`hand`: a human hand holding the handle, a mass-spring-damper (see :mod:`.human`);
- :func:`imposed_motion`: the hand moving the link along a sinusoid (backdrivability test).

Logs keep SI units inside (pressures in Pa); :meth:`BenchLog.to_csv` writes them in bar, the
unit of the bench's log files.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from rdht._validate import InputError
from rdht.control import kernel as ctl_kernel
from rdht.control.controller import TorqueController
from rdht.ident import excitation

from . import physics
from .human import POSTURES, ArmImpedance, JointArm
from .params import TwinParams, paper_bench


@dataclass(frozen=True)
class OutputCondition:
    """What holds the tip behind the load cell: a mass (kg, on top of the handle; ``inf`` =
    pinned to ground) on a spring and damper (N/m, N s/m at the lever b) to a reference tip
    angle (rad) that may move over time."""

    name: str
    mass_kg: float
    damping_n_s_m: float
    stiffness_n_m: float
    motion_amplitude_rad: float = 0.0
    motion_freq_hz: float = 0.0

    def reference(self, n_samples: int, dt: float) -> np.ndarray:
        """The tip's reference angle (rad) at the ``n_samples + 1`` tick edges of a run."""
        if self.motion_amplitude_rad == 0.0:
            return np.zeros(n_samples + 1)
        t = np.arange(n_samples + 1) * dt
        return self.motion_amplitude_rad * np.sin(2 * np.pi * self.motion_freq_hz * t)


def clamped(params: TwinParams | None = None) -> OutputCondition:
    """The load cell fixed to ground (``params`` kept for callers that pass it; the load cell's
    own stiffness is in ``params.output``)."""
    return OutputCondition("clamped", math.inf, 0.0, 0.0)


def free_link() -> OutputCondition:
    """The handle alone behind the load cell, nothing holding it."""
    return OutputCondition("free", 0.0, 0.0, 0.0)


def hand(posture: int | ArmImpedance | JointArm, params: TwinParams | None = None) -> OutputCondition:
    """A hand on the handle: one of :data:`POSTURES`, an impedance at the handle, or a
    :class:`JointArm` about the joint's axis (reflected to the handle at ``params``' lever)."""
    if isinstance(posture, JointArm):
        posture = posture.at_lever((params or paper_bench()).output.lever_m)
    arm = POSTURES[posture] if isinstance(posture, int) else posture
    return OutputCondition(f"hand: {arm.name}", arm.mass_kg, arm.damping_n_s_m, arm.stiffness_n_m)


def imposed_motion(amplitude_deg: float, freq_hz: float, arm: ArmImpedance | None = None) -> OutputCondition:
    """The user moves the link +/- ``amplitude_deg`` at ``freq_hz``; the hand is modelled as a
    stiff arm (the user imposes the motion) following the sinusoid."""
    arm = arm or POSTURES["moving"]
    return OutputCondition(
        f"imposed {amplitude_deg:g} deg at {freq_hz:g} Hz",
        arm.mass_kg,
        arm.damping_n_s_m,
        arm.stiffness_n_m,
        math.radians(amplitude_deg),
        freq_hz,
    )


@dataclass(frozen=True)
class BenchLog:
    """What a real bench logs, at 1 kHz: time (s), T_d, T_p, T_o (Nm), p_A, p_B (Pa),
    theta_m (rad); plus the twin's true values (T_p_true, T_o_true, theta_o, T_m).
    :meth:`to_csv` writes the bench's log columns with p_A, p_B in bar."""

    t_s: np.ndarray
    channels: dict

    def __getitem__(self, name: str) -> np.ndarray:
        return self.channels[name]

    LOG_COLUMNS = ("T_d", "T_p", "T_o", "p_A", "p_B", "theta_m")

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write the bench's log columns to ``path`` (pressures in bar), as a bench's logger would."""
        cols = {"t": self.t_s}
        # pressures are Pa inside, bar in the file (the unit a bench's sensors report)
        cols.update({c: self.channels[c] * (1e-5 if c in ("p_A", "p_B") else 1.0) for c in self.LOG_COLUMNS})
        excitation.write_columns(
            path,
            cols,
            units={"t": "s", "T_d": "Nm", "T_p": "Nm", "T_o": "Nm", "p_A": "bar", "p_B": "bar", "theta_m": "rad"},
        )


def _run_external(p, x, ring, k0, sp, ref, noise, ctl, log, dt) -> None:
    """The closed loop of :func:`physics.run` with a controller outside numba: per tick, the
    sensors are sampled (:func:`physics.sense`, pure), the controller steps on the measured
    T_p, and one open-loop tick of :func:`physics.run` applies its command (it samples the
    same sensors again, identically, and advances the physics)."""
    scratch = np.zeros(physics.N_CHANNELS)
    cmd = np.zeros(1)
    no_ctl = np.zeros(1)
    # the tick's log row, copied into the log after it: a row of the channel-major log is neither
    # C- nor Fortran-contiguous, a layout numba would compile the whole loop for once more
    row = np.zeros((1, physics.N_CHANNELS))
    for k in range(sp.size):
        physics.sense(p, x, ref[k], (ref[k + 1] - ref[k]) / dt, noise[k], scratch)
        cmd[0] = ctl.step(sp[k], scratch[physics.C_TP])
        physics.run(p, x, ring, k0 + k, cmd, sp[k : k + 1], ref[k : k + 2], noise[k : k + 1], False, no_ctl, row)
        log[k] = row[0]


class Bench:
    """The paper's bench as a digital twin.

    Parameters
    ----------
    params : TwinParams, optional
        Default: :func:`rdht.twin.params.paper_bench` with a 1.5 m hose.
    seed : int or numpy.random.SeedSequence
        Seeds the sensors' static errors and their noise; same seed, same logs. A
        ``SeedSequence`` lets a caller derive one stream per experiment (e.g. from a bench seed
        and the experiment's name), so adding or reordering runs never changes another's.
    noise : bool
        False gives a noise-free bench (ideal sensors: no noise, offset, gain error).

    A bench's runs draw their noise from its one generator in turn (inside the compiled loop,
    which advances the generator itself): run one bench from one thread at a time, and give
    parallel runs a bench each.
    """

    def __init__(
        self, params: TwinParams | None = None, seed: int | np.random.SeedSequence = 0, noise: bool = True
    ) -> None:
        self.params = params or paper_bench()
        if isinstance(seed, np.random.SeedSequence):
            self.seed = seed
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0:
            self.seed = int(seed)
        else:
            raise InputError(f"seed must be an integer >= 0 or a numpy.random.SeedSequence, got {seed!r}")
        self.noise = bool(noise)
        self._rng = np.random.default_rng(self.seed)
        s = self.params.sensors
        if self.noise:
            gains = tuple(1.0 + self._rng.uniform(-s.pressure_gain_error, s.pressure_gain_error, 2))
            offsets = tuple(self._rng.uniform(-s.pressure_offset_pa, s.pressure_offset_pa, 2))
        else:
            gains, offsets = (1.0, 1.0), (0.0, 0.0)
        self._sensor_cal = (gains, offsets)

    @classmethod
    def with_hose(cls, hose_length_m: float, seed: int | np.random.SeedSequence = 0, noise: bool = True) -> Bench:
        """The paper's bench with a hose of ``hose_length_m`` (m)."""
        return cls(paper_bench(hose_length_m), seed=seed, noise=noise)

    @classmethod
    def from_file(cls, path, seed: int | np.random.SeedSequence = 0, noise: bool = True) -> Bench:
        """The bench described by a twin file (``twin.json``, see :mod:`rdht.twin.twinfile`)."""
        from .twinfile import load

        return cls(load(path), seed=seed, noise=noise)

    @property
    def dt(self) -> float:
        """The sample period, s."""
        return self.params.sample_period_s

    def _noise_std(self) -> np.ndarray:
        """The sensors' noise (standard deviations of p_A, p_B in Pa and F_o in N)."""
        s = self.params.sensors
        return np.array([s.pressure_noise_pa, s.pressure_noise_pa, s.load_cell_noise_n])

    def _noise(self, n: int) -> np.ndarray:
        """The sensors' noise of ``n`` ticks, (n, 3), drawn as :func:`physics.run_drawing` draws it."""
        if not self.noise:
            return np.zeros((n, 3))
        z = self._rng.standard_normal((n, 3))
        z *= self._noise_std()
        return z

    def run(
        self,
        condition: OutputCondition,
        commands=None,
        controller=None,
        setpoint=None,
        settle_s: float = 1.0,
        initial_command: float | None = None,
    ) -> BenchLog:
        """Run one experiment from rest.

        Open loop: ``commands`` (T_d per sample, Nm). Closed loop: ``controller`` and
        ``setpoint`` (T_sp per sample); the controller's state is copied, not changed. The
        controller is a :class:`TorqueController` (its compiled kernel runs inside the twin's
        loop) or any object with ``dt``, ``copy()``, ``prime(command)`` and
        ``step(setpoint, measurement)``, such as the generated C of
        :class:`rdht.export.c.CompiledController` (software in the loop, stepped per tick). Before
        logging, the bench settles for ``settle_s`` at ``initial_command`` (default: the
        first command or setpoint), so a bias does not start with a step.
        """
        if isinstance(condition, JointArm):  # an arm about the joint's axis, held like a hand
            condition = hand(condition, self.params)
        if (commands is None) == (controller is None):
            raise InputError("give either commands (open loop) or a controller with a setpoint (closed loop)")
        if controller is not None:
            if setpoint is None:
                raise InputError("a closed-loop run needs a setpoint")
            if abs(controller.dt - self.dt) > 1e-15:
                raise InputError(f"the controller runs at dt={controller.dt}, the bench at {self.dt}")
            sp = np.ascontiguousarray(setpoint, dtype=float)
            n = sp.size
            cmd = sp  # the loop's length; a closed loop reads no commands
            if isinstance(controller, TorqueController):
                ctl, external = controller.state.copy(), None
            else:  # software in the loop: an external controller, stepped tick by tick
                ctl, external = np.zeros(1), controller.copy()
        else:
            cmd = np.ascontiguousarray(commands, dtype=float)
            n = cmd.size
            sp = cmd  # an open loop reads no setpoints
            ctl = np.zeros(1)
        if n < 1:
            raise InputError("an experiment needs at least one sample")
        if not np.all(np.isfinite(cmd)):  # cmd is sp in a closed loop
            raise InputError("commands and setpoints must be finite")
        gains, offsets = self._sensor_cal
        p = physics.pack(
            self.params, condition.mass_kg, condition.damping_n_s_m, condition.stiffness_n_m, gains, offsets
        )
        x, ring = physics.initial_state(p)
        u0 = float(cmd[0] if controller is None else sp[0]) if initial_command is None else float(initial_command)
        k0 = physics.settle(p, x, ring, u0, int(round(settle_s / self.dt)))
        if k0 > 0 and controller is not None:
            # the controller starts in the equilibrium of the settled bench: its integral
            # holds the settled command and its predictor models sit at that output
            if external is None:
                ctl_kernel.prime(ctl, u0)
            else:
                external.prime(u0)
        ref = condition.reference(n, self.dt)
        # channel-major storage, handed to the kernel as its (sample, channel) view: each
        # channel is then one contiguous row, kept without a strided copy; not cleared first,
        # since every tick writes every channel
        rows = np.empty((physics.N_CHANNELS, n))
        log = rows.T
        if controller is not None and external is not None:
            _run_external(p, x, ring, k0, sp, ref, self._noise(n), external, log, p[physics.P_DT])
        elif self.noise:  # the noise drawn inside the compiled loop, the same stream as _noise
            physics.run_drawing(
                p, x, ring, k0, cmd, sp, ref, self._rng, self._noise_std(), controller is not None, ctl, log
            )
        else:
            physics.run(p, x, ring, k0, cmd, sp, ref, self._noise(n), controller is not None, ctl, log)
        ch = dict(zip(physics.CHANNELS, rows, strict=True))
        t_s = np.arange(n, dtype=float)
        t_s *= self.dt  # in place: the same products as np.arange(n) * dt, one array fewer
        return BenchLog(t_s=t_s, channels=ch)

    def chirp(
        self, f0_hz=0.0, f1_hz=100.0, duration_s=20.0, amplitude=0.5, bias=0.0, condition: OutputCondition | None = None
    ) -> BenchLog:
        """The clamped open-loop identification experiment (T_d a linear chirp)."""
        ex = excitation.chirp(f0_hz, f1_hz, duration_s, amplitude, bias=bias, fs_hz=1.0 / self.dt)
        return self.run(condition or clamped(self.params), commands=ex.value)
