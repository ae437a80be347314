"""What defines a controller, validated once: the PID, the predictor model, the limits and the
structure (:class:`ControllerConfig`), with the checks of a sample period and of a design
target, and the kernel coefficients a configuration gives.

The runtime object (:class:`rdht.control.controller.TorqueController`) and the ctl.json reader
(:mod:`rdht.control.ctlfile`) both build on this module, so a file is checked against the same
rules as a controller built in Python.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np

from rdht import _validate
from rdht._validate import InputError
from rdht.control import equations as eq
from rdht.control import kernel
from rdht.control.filters import Biquad, ErrorFilter
from rdht.control.loop import LoopPolynomials, loop_polynomials
from rdht.control.structures import STRUCTURES
from rdht.control.tuning import DiscretePid, tune_discrete
from rdht.model.plant import DiscretePlant, PlantModel

#: sample periods the design supports, s: below 1 us no drive runs a torque loop and the
#: sampled plant poles round to 1; above 1 s no plant of this kind can be controlled
DT_RANGE_S = (1e-6, 1.0)
#: target damping the method supports: below 0.1 the target loop rings for more than five
#: periods, above 10 its slow pole is 200 times slower than the target frequency
TARGET_ZETA_RANGE = (0.1, 10.0)
#: largest torque limit, Nm (1e9: a practical infinity for unsaturated analysis; with gains
#: bounded by MAX_GAIN every product in the kernel stays far from overflow)
MAX_TORQUE_NM = 1e9
#: largest |c0|, |r_i|, |r_f|: beyond this no torque loop is meant (and products could overflow)
MAX_GAIN = 1e6


def check_sampling(dt: float, delay_s: float = 0.0) -> float:
    """Validate a sample period (s) and the predictor delay it implies; returns dt as float."""
    dt = _validate.positive("dt", dt)
    lo, hi = DT_RANGE_S
    if not (lo <= dt <= hi):
        raise InputError(
            f"dt must lie in [{lo:g}, {hi:g}] s, the sample periods the sampled design supports, got {dt!r}"
        )
    n = delay_s / dt
    if n > eq.MAX_DELAY_SAMPLES:
        raise InputError(
            f"the plant delay of {delay_s!r} s is {n:.4g} samples at dt={dt!r} s; the delay "
            f"line holds at most {eq.MAX_DELAY_SAMPLES} samples"
        )
    return dt


def check_target(plant: PlantModel, target_freq_hz: float, target_zeta: float, dt: float) -> tuple[float, float]:
    """Validate a design target (Hz, damping) for ``plant`` at period ``dt`` (s)."""
    f = _validate.positive("target_freq_hz", target_freq_hz)
    z = _validate.positive("target_zeta", target_zeta)
    lo, hi = TARGET_ZETA_RANGE
    if not (lo <= z <= hi):
        raise InputError(
            f"target_zeta must lie in [{lo:g}, {hi:g}] (below, the target loop barely "
            f"settles; above, its slow pole does nothing), got {z!r}"
        )
    nyq = 0.5 / dt
    if not f < nyq:
        raise InputError(f"target_freq_hz={f!r} must be below the Nyquist frequency {nyq:g} Hz of dt={dt!r} s")
    if not f * dt >= 1e-6:  # as for the plant below: a loop slower than that is not a torque loop
        raise InputError(
            f"target_freq_hz={f!r} is below 1e-6 cycles per sample at dt={dt!r} s (>= {1e-6 / dt:g} Hz); "
            "the sampled design cannot resolve it"
        )
    if not plant.freq_hz * dt >= 1e-6:
        raise InputError(
            f"the plant's natural frequency {plant.freq_hz!r} Hz is below 1e-6 cycles per "
            f"sample at dt={dt!r} s; the sampled design cannot resolve it"
        )
    if not plant.freq_hz < nyq:
        raise InputError(
            f"the plant's natural frequency {plant.freq_hz!r} Hz is not below the Nyquist "
            f"frequency {nyq:g} Hz of dt={dt!r} s; sample faster"
        )
    return f, z


def tune_target(plant: PlantModel, target_freq_hz: float, target_zeta: float, dt: float) -> DiscretePid:
    """:func:`rdht.control.tuning.tune_discrete`, whose ValueError (a target the sampled design
    cannot reach) is the user's input problem: raised as InputError so the CLI reports it in
    one line."""
    try:
        return tune_discrete(plant, target_freq_hz, target_zeta, dt)
    except InputError:
        raise
    except ValueError as exc:
        raise InputError(str(exc)) from None


def check_pid(pid: DiscretePid) -> None:
    """Refuse gains beyond +/- :data:`MAX_GAIN` (no torque loop means them; products could overflow)."""
    for name in ("c0", "r_i", "r_f"):
        v = getattr(pid, name)
        if not abs(v) <= MAX_GAIN:
            raise InputError(f"{name} must lie within +/- {MAX_GAIN:g}, got {v!r}")


def check_structure(structure: str, allowed: tuple[str, ...] = ()) -> str:
    """Refuse a structure that is not registered (nor one of ``allowed``, e.g. "auto")."""
    if structure not in allowed and structure not in STRUCTURES:
        raise InputError(f"structure must be one of {(*allowed, *STRUCTURES)}, got {structure!r}")
    return structure


@dataclass(frozen=True)
class ControllerConfig:
    """Everything that defines a controller, validated once: the discrete PID, the predictor's
    plant model (None without one), whether the predictor runs, the torque limit, the command
    on a fault and the error clip (Nm), the predictor delay's handling, the structure and its
    model-error filter F(z)."""

    pid: DiscretePid
    model: PlantModel | None
    smith: bool
    torque_limit: float
    safe_output: float
    error_limit: float
    delay_handling: str
    structure: str = "smith"
    error_filter: ErrorFilter = field(default_factory=ErrorFilter)

    def __post_init__(self) -> None:
        _validate.positive("torque_limit", self.torque_limit)
        if self.torque_limit > MAX_TORQUE_NM:
            raise InputError(f"torque_limit must be <= {MAX_TORQUE_NM:g} Nm, got {self.torque_limit!r}")
        _validate.finite("safe_output", self.safe_output)
        if abs(self.safe_output) > self.torque_limit:
            raise InputError(
                f"safe_output must lie within +/- torque_limit={self.torque_limit}, got {self.safe_output!r}"
            )
        _validate.positive("error_limit", self.error_limit)
        if self.error_limit > 10 * MAX_TORQUE_NM:
            raise InputError(f"error_limit must be <= {10 * MAX_TORQUE_NM:g} Nm, got {self.error_limit!r}")
        if self.smith and self.model is None:
            raise InputError("smith=True needs a plant model for the predictor")
        if self.delay_handling not in ("exact", "round"):
            raise InputError(f"delay_handling must be 'exact' or 'round', got {self.delay_handling!r}")
        check_structure(self.structure)
        if isinstance(self.error_filter, Biquad):  # one section: the cascade with an identity second
            object.__setattr__(self, "error_filter", ErrorFilter(first=self.error_filter))
        if not isinstance(self.error_filter, ErrorFilter):
            raise TypeError("error_filter must be an rdht.control.filters.ErrorFilter (or Biquad)")
        check_pid(self.pid)
        check_sampling(self.pid.dt_s, self.model.delay_s if (self.smith and self.model) else 0.0)

    def predictor(self) -> DiscretePlant | None:
        """The sampled model the predictor runs (None without predictor)."""
        if not self.smith:
            return None
        return self.model.discretize(self.pid.dt_s, delay=self.delay_handling)

    def __getstate__(self) -> dict:
        """The configuration's fields without its kept loop (formed again on demand), so that a
        configuration pickles and deep-copies the same whether or not its loop was formed."""
        state = dict(self.__dict__)
        state.pop("loop", None)
        return state

    @functools.cached_property
    def loop(self) -> LoopPolynomials:
        """The loop polynomials of this controller (its PID, predictor model and F), formed once
        per configuration: the stability tests of one design (its model, the plant frequency
        off either way, a refusal to save it) then share the loop's own factors."""
        return loop_polynomials(self.pid, self.error_filter, self.predictor())

    def coefficients(self) -> dict:
        """Every kernel parameter by name (the exact numbers every back end uses)."""
        pid = self.pid
        k_i, k_f = kernel.antiwindup_gains(pid.c0, pid.r_i, pid.r_f, pid.a)
        dp = self.predictor()
        if dp is None:
            z2 = np.zeros(2)
            model = {"phi": np.zeros((2, 2)), "gamma": z2, "gamma_a": z2, "gamma_b": z2, "c": z2, "delay_samples": 0}
        else:
            model = {
                "phi": dp.phi,
                "gamma": dp.gamma,
                "gamma_a": dp.gamma_a,
                "gamma_b": dp.gamma_b,
                "c": dp.c,
                "delay_samples": dp.delay_samples,
            }
        return eq.coefficients(
            c0=pid.c0,
            r_i=pid.r_i,
            r_f=pid.r_f,
            a=pid.a,
            k_i=k_i,
            k_f=k_f,
            torque_limit=self.torque_limit,
            safe_output=self.safe_output,
            error_limit=self.error_limit,
            error_filter=self.error_filter,
            **model,
        )

    def pack(self) -> np.ndarray:
        """A fresh kernel array of these coefficients, state at rest."""
        return kernel.pack_coefficients(self.coefficients())

    def replace(self, **changes) -> ControllerConfig:
        """A copy with ``changes`` (validated again)."""
        return dataclasses.replace(self, **changes)
