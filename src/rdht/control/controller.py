"""The 1 kHz runtime torque controller: control law (3), a filtered PID with Smith predictor.

The object holds one preallocated float array and calls the compiled kernel of
:mod:`rdht.control.kernel`, generated from the one description of the difference equations
in :mod:`rdht.control.equations` (which also generates the C and Structured Text exports);
the simulators call the same kernel, so what is simulated is what runs.

Fault policy. ``fault`` holds the bits of the last sample:

- 1: setpoint not finite (or beyond +/- ``INPUT_LIMIT_NM`` = 1e9 Nm, a magnitude no sensor reports);
- 2: measurement not finite (or beyond +/- 1e9 Nm);
- 4: internal state not finite: the state is re-initialised to rest at ``safe_output`` (never
  reached with validated coefficients; a guard, not a code path); also raised by
  :meth:`TorqueController.prime` given a non-finite command (it then primes at ``safe_output``).

On a fault the sample's command is ``safe_output`` (default 0 Nm: the motor stops pushing and
the transmission is passive and backdrivable), the PID state is frozen and the predictor
models are driven by the command actually sent, so they keep mirroring the plant. On the first
good sample the PID restarts bumplessly from the command actually sent. Finite but large errors
are clipped to +/- ``error_limit``. The command is always finite and within +/- ``torque_limit``.
"""

from __future__ import annotations

import math
import numbers
import operator
import warnings

import numpy as np

from rdht import _validate
from rdht._memo import Memo, content_key
from rdht._validate import InputError
from rdht.control import ctlfile, kernel, structures
from rdht.control import equations as eq
from rdht.control.config import (  # noqa: F401  (DT_RANGE_S ... MAX_GAIN: importable from here as before)
    DT_RANGE_S,
    MAX_GAIN,
    MAX_TORQUE_NM,
    TARGET_ZETA_RANGE,
    ControllerConfig,
    check_pid,
    check_sampling,
    check_structure,
    check_target,
    tune_target,
)
from rdht.control.filters import Biquad, ErrorFilter
from rdht.control.structures import STRUCTURES
from rdht.control.tuning import DiscretePid, KbPid, ParallelPid, discretize_pid
from rdht.model.constants import MOTOR_PEAK_TORQUE_NM, SAMPLE_PERIOD_S
from rdht.model.plant import PlantModel

#: the old name of :func:`rdht.control.config.tune_target`
_tune = tune_target


def _strict_bool(name: str, value) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise TypeError(f"{name} must be True or False, got {value!r}")


def _real(name: str, value) -> float:
    """One cast to float for the kernel's single compiled signature; non-numbers are errors."""
    if isinstance(value, (bool, np.bool_, numbers.Real)):
        try:
            return float(value)
        except OverflowError:  # an int beyond the float range
            return math.inf if value > 0 else -math.inf
    raise TypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")


def _check_record_target(target) -> tuple[float, float] | None:
    """A design target as (target_freq_hz, target_zeta), both > 0, or None."""
    if target is None:
        return None
    if not isinstance(target, (tuple, list)) or len(target) != 2:
        raise InputError(f"target must be (target_freq_hz, target_zeta) or None, got {target!r}")
    return (_validate.positive("target_freq_hz", target[0]), _validate.positive("target_zeta", target[1]))


class _Structures:
    """Class attribute that always reflects :data:`rdht.control.structures.STRUCTURES`."""

    def __get__(self, obj, cls=None) -> tuple[str, ...]:
        return tuple(STRUCTURES)


def _from_config(name: str, doc: str) -> property:
    """A read-only property of :class:`TorqueController` giving its configuration's ``name``
    (the controller's fixed settings live in one frozen configuration object)."""
    return property(operator.attrgetter(f"_config.{name}"), doc=doc)


#: structure "auto"'s choices, by content: a report, the studio page and a saved file ask for
#: the same plant's choice again
_CHOICES = Memo(maxsize=64)


def _structure_choice(plant: PlantModel, pid, target_freq_hz: float, dt: float, certificate):
    """:func:`rdht.control.structures.choose_structure` of the design, with the index on the
    measured FRF of ``certificate`` (None: the model alone), kept by content (the plant, the
    PID, the target, the period and the certificate's model error): the choice is a pure
    function of them, and the one costly step of an "auto" design. The kept choice is only
    read (its options copied, its record made afresh by the constructor)."""

    def compute():
        frf_index = None
        if certificate is not None:
            from rdht.control import robust  # only when a certificate is given

            def frf_index(filt):
                return robust.filter_index(certificate.error, plant, pid, filt, dt, certificate.beyond_band_error)

        return structures.choose_structure(plant, pid, target_freq_hz, frf_index=frf_index)

    measured = None if certificate is None else (certificate.error, certificate.beyond_band_error)
    try:
        key = content_key("choose_structure", plant, pid, float(target_freq_hz), float(dt), measured)
    except TypeError:  # a stand-in certificate that cannot be keyed by content: computed, not kept
        return compute()
    return _CHOICES.get(key, compute)


class TorqueController:
    """Per-sample torque controller, control law (3) of the paper.

    Parameters
    ----------
    gains : DiscretePid, KbPid or ParallelPid
        The PID. Continuous gains are discretized with ``discretization``.
    model : PlantModel, optional
        Plant model for the Smith predictor (needed when ``smith`` is True), delay in the
        sampled convention (see :mod:`rdht.model.plantfile`).
    dt : float
        Sample period, s, in [1e-6, 1] (default 1e-3).
    smith : bool
        Use the Smith predictor (True) or the bare PID on e = r - y (False).
    torque_limit : float
        Saturation of the command, Nm, in (0, 1e6] (default: the motor's 19.6 Nm peak).
    safe_output : float
        Command on a fault (non-finite input), Nm, within the limit (default 0).
    error_limit : float, optional
        Clip of the error, Nm (default 10 x torque_limit).
    discretization : {"tustin", "matched"}
        Used only when ``gains`` are continuous.
    delay_handling : {"exact", "round"}
        Fractional predictor delay (default) or delay rounded to whole samples.
    structure : str
        One of :attr:`structures` (default "smith", the paper's predictor).
    error_filter : ErrorFilter or Biquad, optional
        F(z) = F1 F2 on the predictor's model-error path (default: the identity of "smith";
        a Biquad is the cascade with an identity second section).
    design_only : bool
        False (default): the compiled kernel is loaded now, before the first sample, so that
        nothing is compiled or loaded inside the loop. True: it is not loaded (numba is not
        even imported, e.g. by ``rdht tune``): gains, coefficients, analysis, ``reset``,
        ``prime``, ``set_gains`` and ``save`` work as usual, but ``step`` raises RuntimeError;
        ``copy(design_only=False)`` gives a controller that runs.
    target : (float, float), optional
        (target_freq_hz, target_zeta) the gains are the design of (:meth:`design` sets it;
        ctl.json records it). None: gains not designed from a target.
    structure_options : dict, optional
        The options F(z) was designed with (what :meth:`set_gains` designs it with again).
    structure_choice : dict, optional
        What ``structure="auto"`` chose and why (a record, see :attr:`structure_choice`).

    Examples
    --------
    >>> plant = PlantModel.from_table1(150)
    >>> ctl = TorqueController.design(plant, target_freq_hz=25.0, target_zeta=0.7071)
    >>> u = ctl.step(1.0, 0.0)
    >>> 0.0 < u < 19.6
    True
    """

    #: the controller structures (a tuple of names), "smith" (the paper's) first and the default
    structures = _Structures()

    FAULT_SETPOINT = eq.FAULT_SETPOINT
    FAULT_MEASUREMENT = eq.FAULT_MEASUREMENT
    FAULT_STATE = eq.FAULT_STATE

    def __init__(
        self,
        gains,
        model: PlantModel | None = None,
        dt: float = SAMPLE_PERIOD_S,
        smith: bool = True,
        torque_limit: float = MOTOR_PEAK_TORQUE_NM,
        safe_output: float = 0.0,
        error_limit: float | None = None,
        discretization: str = "tustin",
        delay_handling: str = "exact",
        structure: str = "smith",
        error_filter: ErrorFilter | Biquad | None = None,
        *,
        design_only: bool = False,
        target: tuple[float, float] | None = None,
        structure_options: dict | None = None,
        structure_choice: dict | None = None,
    ) -> None:
        smith = _strict_bool("smith", smith)
        self._design_only = _strict_bool("design_only", design_only)
        if model is not None and not isinstance(model, PlantModel):
            raise TypeError(f"model must be a PlantModel, got {type(model).__name__}")
        dt = check_sampling(dt, model.delay_s if (smith and model is not None) else 0.0)
        if isinstance(gains, (KbPid, ParallelPid)):
            pid = discretize_pid(gains, dt, method=discretization)
        elif isinstance(gains, DiscretePid):
            if abs(gains.dt_s - dt) > 1e-15:
                raise InputError(f"gains were designed for dt_s={gains.dt_s!r} but dt={dt!r}")
            pid = gains
        else:
            raise TypeError("gains must be a DiscretePid, KbPid or ParallelPid")
        torque_limit = _validate.positive("torque_limit", torque_limit)
        if torque_limit > MAX_TORQUE_NM:
            raise InputError(f"torque_limit must be <= {MAX_TORQUE_NM:g} Nm, got {torque_limit!r}")
        if error_limit is None:
            error_limit = 10.0 * torque_limit
        config = ControllerConfig(
            pid=pid,
            model=model,
            smith=smith,
            torque_limit=torque_limit,
            safe_output=_validate.finite("safe_output", safe_output),
            error_limit=_validate.positive("error_limit", error_limit),
            delay_handling=delay_handling,
            structure=structure,
            error_filter=ErrorFilter.of(error_filter),
        )
        self._setup(config, gains, target, structure_options, structure_choice)

    def _setup(self, config, gains_given, target, structure_options, structure_choice, coefficients=None) -> None:
        """Become the controller of the validated ``config`` (what the constructor and
        :meth:`from_record` share): the gains as given, the design's record, and the kernel of
        ``config``'s coefficients (``coefficients``, by name, when they are given as stored)."""
        self._config = config
        self._gains_given = gains_given
        model, dt = config.model, config.pid.dt_s
        if config.smith and config.delay_handling == "round" and model is not None:
            exact = model.delay_s / dt
            if abs(exact - round(exact)) > 1e-9:
                warnings.warn(
                    f"predictor delay rounded from {exact:.3g} to {round(exact)} samples; "
                    "delay_handling='exact' keeps the fraction",
                    stacklevel=3,
                )
        self._target = _check_record_target(target)
        if structure_options is not None and not isinstance(structure_options, dict):
            raise TypeError(f"structure_options must be a dict or None, got {structure_options!r}")
        self._structure_options: dict = dict(structure_options or {})
        if structure_choice is not None and not isinstance(structure_choice, dict):
            raise TypeError(f"structure_choice must be a dict or None, got {structure_choice!r}")
        self._structure_choice: dict | None = structure_choice
        self._install(config.pack() if coefficients is None else kernel.pack_coefficients(coefficients))

    def _install(self, s: np.ndarray) -> None:
        self._s = s
        if self._design_only:
            self.step = self._refuse_step
            return
        kernel.warm(s)  # compile (or load from cache) now, not in the loop
        ks, real, floats = kernel.step, float, (float, np.float64)

        # the per-sample path: one cast to float (every argument type hits the one compiled
        # signature), checked for anything but float and np.float64 (float() would parse a str),
        # the compiled kernel bound to this controller's array; an instance attribute shadowing
        # the documented method below
        def step(setpoint, measurement):
            if type(setpoint) is float and type(measurement) is float:
                return ks(s, setpoint, measurement)
            if type(setpoint) in floats and type(measurement) in floats:
                return ks(s, real(setpoint), real(measurement))
            return ks(s, _real("setpoint", setpoint), _real("measurement", measurement))

        step.__doc__ = TorqueController.step.__doc__
        self.step = step

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def design(
        cls,
        plant: PlantModel,
        target_freq_hz: float,
        target_zeta: float,
        dt: float = SAMPLE_PERIOD_S,
        smith: bool = True,
        torque_limit: float = MOTOR_PEAK_TORQUE_NM,
        structure: str = "smith",
        structure_options: dict | None = None,
        certificate=None,
        **kwargs,
    ) -> TorqueController:
        """Design from an identified plant (sampled-convention delay) and a target (w_t, xi_t):
        equation (7) done exactly on the ZOH-sampled plant
        (:func:`rdht.control.tuning.tune_discrete`); ``structure`` picks F(z).

        ``structure="auto"`` chooses the structure and its options for this plant
        (:func:`rdht.control.structures.choose_structure`): the best disturbance rejection
        among the designs no less robust than the paper's "smith" on the model and, with
        ``certificate`` (a :class:`rdht.control.robust.Certificate` of the measured FRF), on
        the measured FRF; what was chosen and why is :attr:`structure_choice` (and ctl.json's
        "structure_choice"). ``structure_options`` is refused with "auto"."""
        smith = _strict_bool("smith", smith)
        if not isinstance(plant, PlantModel):
            raise TypeError(f"plant must be a PlantModel, got {type(plant).__name__}")
        dt = check_sampling(dt, plant.delay_s if smith else 0.0)
        f, z = check_target(plant, target_freq_hz, target_zeta, dt)
        check_structure(structure, ("auto",))
        pid = tune_target(plant, f, z, dt)
        choice = None
        if structure == "auto":
            if structure_options:
                raise InputError(
                    f"structure 'auto' chooses its own options, got structure_options={structure_options!r}"
                )
            if not smith:
                raise InputError("structure 'auto' compares predictor structures: it needs smith=True")
            choice = _structure_choice(plant, pid, f, dt, certificate)
            structure, structure_options = choice.structure, choice.options
        filt = STRUCTURES[structure](plant, pid, dt, **(structure_options or {}))
        return cls(
            pid,
            model=plant,
            dt=dt,
            smith=smith,
            torque_limit=torque_limit,
            structure=structure,
            error_filter=filt,
            target=(f, z),
            structure_options=dict(structure_options or {}),
            structure_choice=None if choice is None else choice.to_dict(),
            **kwargs,
        )

    @classmethod
    def load(cls, path, design_only: bool = False) -> TorqueController:
        """Read a ctl.json (:mod:`rdht.control.ctlfile`); ValueError (one sentence) on a bad file.
        ``design_only`` as in the constructor (True: the compiled kernel is not loaded, e.g. to
        export the controller)."""
        design_only = _strict_bool("design_only", design_only)
        return cls.from_record(ctlfile.read_record(path), design_only=design_only)

    @classmethod
    def from_record(cls, record: ctlfile.ControllerRecord, design_only: bool = False) -> TorqueController:
        """The controller of a :class:`rdht.control.ctlfile.ControllerRecord` (what a ctl.json
        holds), running exactly the record's kernel coefficients, so that a loaded file computes
        the numbers it stores bit for bit. ``design_only`` as in the constructor."""
        ctl = cls.__new__(cls)  # the record's configuration is validated: no constructor call
        ctl._design_only = _strict_bool("design_only", design_only)
        ctl._setup(
            record.config,
            record.given_gains,
            record.target,
            record.structure_options,
            record.structure_choice,
            record.coefficients,
        )
        return ctl

    def record(self) -> ctlfile.ControllerRecord:
        """What a ctl.json holds of this controller (:class:`rdht.control.ctlfile.ControllerRecord`)."""
        return ctlfile.ControllerRecord(
            config=self._config,
            target=self._target,
            structure_options=dict(self._structure_options),
            structure_choice=self._structure_choice,
            given_gains=self._gains_given,
            coefficients=self.coefficients,
        )

    def save(self, path) -> None:
        """Write this controller as ctl.json, atomically (:func:`rdht.control.ctlfile.save_controller`)."""
        ctlfile.save_controller(self, path)

    def _refuse_step(self, setpoint, measurement):
        raise RuntimeError(
            "this controller was built with design_only=True and has no compiled kernel loaded "
            "(loading it inside the control loop is not real-time safe); step a copy made with "
            "copy(design_only=False)"
        )

    # -- runtime -------------------------------------------------------------------------------
    def step(self, setpoint: float, measurement: float) -> float:
        """One sample: setpoint T_sp and measured T_p (Nm) in, desired motor torque T_d out.
        Always finite and within +/- torque_limit; see the fault policy of the module."""
        return self.step(setpoint, measurement)  # pragma: no cover - shadowed per instance

    def reset(self) -> None:
        """Clear all state (PID, predictor models, filter, delay line, fault counters)."""
        kernel.reset(self._s, compiled=not self._design_only)

    def prime(self, command: float) -> None:
        """Reset into the steady state of a constant ``command`` (Nm): for starting on a bench
        already settled at that torque, without a transient. Beyond the limit it is saturated;
        a non-finite command primes at ``safe_output`` and sets fault bit 4."""
        kernel.prime(self._s, _real("command", command), compiled=not self._design_only)

    def retune(self, target_freq_hz: float, target_zeta: float) -> None:
        """New target (w_t, xi_t) while running, without a bump in the output."""
        if self._config.model is None:
            raise InputError("retune needs the plant model the controller was designed from")
        f, z = check_target(self._config.model, target_freq_hz, target_zeta, self.dt)
        self.set_gains(tune_target(self._config.model, f, z, self.dt))
        self._target = (f, z)

    def set_gains(self, pid: DiscretePid) -> None:
        """Swap the PID coefficients bumplessly: the integral state is re-solved so that, for an
        unchanged error, the new controller continues from the last command."""
        if not isinstance(pid, DiscretePid):
            raise TypeError("set_gains takes a DiscretePid")
        if abs(pid.dt_s - self.dt) > 1e-15:
            raise InputError(f"gains were designed for dt_s={pid.dt_s!r} but the controller runs at {self.dt!r}")
        check_pid(pid)
        cfg = self._config
        filt = None
        if cfg.structure != "smith" and cfg.model is not None:
            # F(z) of these structures is designed from the PID too: redesign it with the new
            # gains before touching the state (its states are re-solved below)
            try:
                filt = STRUCTURES[cfg.structure](cfg.model, pid, self.dt, **self._structure_options)
            except ValueError as exc:
                raise InputError(
                    f"structure {cfg.structure!r} designs its filter F(z) from the PID, and "
                    f"these gains give none ({exc}); use retune, or the 'smith' structure"
                ) from None
        s = self._s
        # the next output is c0 e + i + f; f is kept, so i absorbs the change of c0 at the
        # last error and the output is continuous for an unchanged error
        s[kernel.S_I] += (s[kernel.P_C0] - pid.c0) * s[kernel.S_E]
        kernel.write_gains(s, pid.c0, pid.r_i, pid.r_f, pid.a)
        changes = {"pid": pid}
        if filt is not None:
            # F's states are re-solved to the new filter's steady state at its last input (the
            # model error m): both designs have F(1) = 1, so a settled loop's command does not
            # move even when the model is wrong (m != 0); in a transient F restarts from there
            filt = ErrorFilter.of(filt)
            x = s[eq.INDEX["m"]]
            for prefix, sec in zip(("f", "f2"), filt.sections, strict=True):
                for name, v in sec.to_dict().items():
                    s[eq.INDEX[prefix + name]] = v
                y = (sec.b0 + sec.b1 + sec.b2) / (1.0 + sec.a1 + sec.a2) * x
                s[eq.INDEX[prefix + "z2"]] = sec.b2 * x - sec.a2 * y
                s[eq.INDEX[prefix + "z1"]] = sec.b1 * x - sec.a1 * y + s[eq.INDEX[prefix + "z2"]]
                x = y
            changes["error_filter"] = filt
        self._config = cfg.replace(**changes)
        self._gains_given = pid
        self._target = None

    # -- read-outs -----------------------------------------------------------------------------
    @property
    def config(self) -> ControllerConfig:
        """The validated configuration (:class:`rdht.control.config.ControllerConfig`)."""
        return self._config

    @property
    def state(self) -> np.ndarray:
        """The kernel array (parameters, state, delay line); simulators step a copy of it."""
        return self._s

    @property
    def named_state(self) -> dict:
        """Every state of the kernel by name (see :data:`rdht.control.equations.LAYOUT`)."""
        return kernel.read_state(self._s)

    @property
    def coefficients(self) -> dict:
        """Every kernel parameter by name: the exact numbers the exports carry."""
        return kernel.read_params(self._s)

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return self._config.pid.dt_s

    pid = _from_config("pid", "The discrete PID that runs (a DiscretePid).")

    @property
    def given_gains(self) -> DiscretePid | KbPid | ParallelPid:
        """The gains as they were given (continuous ones before discretization)."""
        return self._gains_given

    model = _from_config("model", "The predictor's plant model (a PlantModel; None without one).")

    smith = _from_config("smith", "Whether the Smith predictor runs (False: the bare PID on e = r - y).")

    @property
    def structure_options(self) -> dict:
        """The options the structure's F(z) was designed with (a copy)."""
        return dict(self._structure_options)

    @property
    def structure_choice(self) -> dict | None:
        """What ``design(..., structure="auto")`` chose and why (None for a structure asked by name)."""
        return getattr(self, "_structure_choice", None)

    structure = _from_config("structure", "The controller structure, one of :attr:`structures`.")

    torque_limit = _from_config("torque_limit", "Saturation of the command, Nm.")

    @property
    def fault(self) -> int:
        """Fault bits of the last sample: 0 ok, 1 setpoint, 2 measurement, 4 internal state."""
        return int(self._s[kernel.S_FAULT])

    @property
    def fault_samples(self) -> int:
        """Samples spent in fault since the last reset."""
        return int(self._s[kernel.S_NFAULT])

    @property
    def last_output(self) -> float:
        """The command of the last sample, Nm."""
        return float(self._s[kernel.S_U])

    @property
    def components(self) -> dict[str, float]:
        """Proportional, integral and filtered parts of the last unsaturated output (Nm)."""
        s = self._s
        return {
            "proportional": float(s[kernel.S_P_OUT]),
            "integral": float(s[kernel.S_I_OUT]),
            "filtered": float(s[kernel.S_F_OUT]),
        }

    @property
    def target(self) -> tuple[float, float] | None:
        """(target_freq_hz, target_zeta) when designed from a target."""
        return self._target

    @property
    def design_only(self) -> bool:
        """True when built with ``design_only=True``: no compiled kernel, ``step`` refused."""
        return self._design_only

    def copy(self, design_only: bool | None = None) -> TorqueController:
        """An independent controller with the same configuration and state; ``design_only``
        (default: this controller's) False loads the compiled kernel, so the copy runs."""
        new = object.__new__(TorqueController)
        new.__dict__.update({k: v for k, v in self.__dict__.items() if k not in ("_s", "step")})
        if design_only is not None:
            new._design_only = _strict_bool("design_only", design_only)
        new._install(self._s.copy())
        return new

    # -- interop -------------------------------------------------------------------------------
    def linear_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) of the controller without saturation or faults: inputs (setpoint,
        measurement), output the command; states i, f, x0, xd, the F(z) states and the last
        d + 1 commands (the delay line as a shift register)."""
        k = self.coefficients
        d = k["d"]
        names = ["i", "f", "x0_0", "x0_1", "xd_0", "xd_1", "fz1", "fz2", "f2z1", "f2z2"]
        names += [f"u{j}" for j in range(1, d + 2)]
        n = len(names)
        pos = {nm: j for j, nm in enumerate(names)}

        def var(nm):
            v = np.zeros(n + 2)
            v[pos[nm]] = 1.0
            return v

        r = np.zeros(n + 2)
        r[n] = 1.0
        y = np.zeros(n + 2)
        y[n + 1] = 1.0
        y0 = k["c_0"] * var("x0_0") + k["c_1"] * var("x0_1")
        yd = k["c_0"] * var("xd_0") + k["c_1"] * var("xd_1")
        m = y - yd
        mf1 = k["fb0"] * m + var("fz1")
        mf = k["f2b0"] * mf1 + var("f2z1")
        e = r - (y0 + mf)
        u = k["c0"] * e + var("i") + var("f")
        hist = {0: u, **{j: var(f"u{j}") for j in range(1, d + 2)}}  # hist[j] = u[k - j]
        ua, ub = hist[d + 1], hist[d]
        new = {
            "i": var("i") + k["r_i"] * e,
            "f": k["a"] * var("f") + k["r_f"] * e,
            "x0_0": k["phi00"] * var("x0_0") + k["phi01"] * var("x0_1") + k["g0"] * u,
            "x0_1": k["phi10"] * var("x0_0") + k["phi11"] * var("x0_1") + k["g1"] * u,
            "xd_0": k["phi00"] * var("xd_0") + k["phi01"] * var("xd_1") + k["ga0"] * ua + k["gb0"] * ub,
            "xd_1": k["phi10"] * var("xd_0") + k["phi11"] * var("xd_1") + k["ga1"] * ua + k["gb1"] * ub,
            "fz1": k["fb1"] * m - k["fa1"] * mf1 + var("fz2"),
            "fz2": k["fb2"] * m - k["fa2"] * mf1,
            "f2z1": k["f2b1"] * mf1 - k["f2a1"] * mf + var("f2z2"),
            "f2z2": k["f2b2"] * mf1 - k["f2a2"] * mf,
            **{f"u{j}": hist[j - 1] for j in range(1, d + 2)},
        }
        rows = np.array([new[nm] for nm in names])
        return rows[:, :n], rows[:, n:], u[None, :n], u[None, n:]

    def to_control(self):
        """The discrete controller (no saturation, no faults) as a python-control discrete-time
        state-space system with inputs (setpoint, measurement) and output command, dt = self.dt.
        Needs the optional ``control`` package."""
        try:
            import control
        except ImportError:
            raise ImportError("to_control needs the optional python-control package (pip install control)") from None
        a, b, c, d = self.linear_state_space()
        return control.ss(
            a, b, c, d, self.dt, inputs=["setpoint", "measurement"], outputs=["command"], name="rdht_torque_controller"
        )

    def __repr__(self) -> str:
        return (
            f"TorqueController(structure={self.structure!r}, smith={self.smith}, dt={self.dt}, "
            f"torque_limit={self.torque_limit}, pid={self.pid})"
        )
