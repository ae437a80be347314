"""ctl.json: a designed controller carried to ``rdht export`` and ``rdht run`` with every number
the kernel uses, so the exported code computes exactly what was designed and tested.

Schema (version 2; version 1 files have no "filter_2" and no f2* coefficients
and load with an identity second section)::

    {"format": "rdht-controller", "version": 2, "structure": "smith", "smith": true,
     "structure_options": {name: number},                               # e.g. {"freq_ratio": 1.2}
     "plant": {"freq_hz", "zeta", "delay_s", "gain", "convention": "sampled"} | null,
     "target": {"freq_hz", "zeta"} | null,
     "dt_s", "torque_limit_nm", "safe_output_nm", "error_limit_nm", "input_limit_nm",
     "delay_handling": "exact" | "round",
     "fault_policy": {"safe_output_nm", "bits": {"1": str, "2": str, "4": str}, "on_fault": str},
     "gains": {"discrete": {"c0", "r_i", "r_f", "a", "method"},       # what runs
               "kb": {"kb_p", "kb_i", "kb_d", "tf_s"} | null,          # continuous (6)/(7)
               "parallel": {"kp", "ki", "kd", "tf_s"} | null},         # continuous (5)
     "filter": {"b0", "b1", "b2", "a1", "a2"},                          # F = F1 F2 of the structure:
     "filter_2": {"b0", "b1", "b2", "a1", "a2"},                        #   its two biquad sections
     "coefficients": {every parameter of rdht.control.equations.LAYOUT},
     "structure_choice": {"requested": "auto", "structure", "structure_options", "reason",
                          "candidates": [...]}}                        # only from structure="auto"

"filter_source": "given" marks an F(z) that is not the structure's design (an ``error_filter``
passed explicitly, or a version 1 file's F re-saved); such an F is checked to be stable, not
"smith"'s, and with a non-zero gain at z = 1, instead of being compared with the design.

A "structure_choice" is a record (readers before it ignore it: no new version); loading keeps it.

This module turns a file into a :class:`ControllerRecord` (and back) without building a
controller: :meth:`rdht.control.controller.TorqueController.load` and ``save`` are the
persistence API on top of it (``TorqueController.from_record`` / ``record``).

Loading rebuilds the configuration from the design fields, checks that the stored coefficients
agree with it (a file edited by hand is refused) and then runs the stored coefficients
exactly, so the Python kernel and every export use the same numbers bit for bit. Every section
is tied to the structure: F(z) ("filter", "filter_2") is the identity for "smith" (and without
a plant) and the structure's design from the plant, the gains and "structure_options"
otherwise (version 1's filtered F followed an earlier rule and is taken as stored); a stated
"target" needs the gains to be its exact design (method "exact"); a top-level key the writer
does not write is refused.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from rdht import _files
from rdht._validate import InputError
from rdht.control import config as cf
from rdht.control import equations as eq
from rdht.control.filters import Biquad, ErrorFilter
from rdht.control.structures import STRUCTURES
from rdht.control.tuning import DiscretePid, KbPid, ParallelPid, tune
from rdht.model.plant import PlantModel
from rdht.model.plantfile import write_text_atomic

FORMAT = "rdht-controller"
VERSION = 2
#: versions this rdht reads
READS_VERSIONS = (1, 2)
#: the second filter section's coefficients, absent from version 1 files: an identity section
_V1_DEFAULTS = {"f2" + k: v for k, v in Biquad().to_dict().items()}  # named as equations.coefficients does
#: stored coefficients must agree with the design they describe to this relative tolerance:
#: far above rounding (1e-16) and far below any change that would matter to the loop
COEFF_RTOL = 1e-9
_MAX_BYTES = 1_000_000  # far above any ctl.json; refuses a wrong file before parsing it
#: how the discrete gains were obtained: the exact design of a target, a discretized continuous
#: PID, or given as they are
METHODS = ("exact", "tustin", "matched", "custom")
_FILTER_KEYS = ("b0", "b1", "b2", "a1", "a2")
_ON_FAULT = (
    "the command is safe_output_nm, the PID state is frozen, the "
    "predictor models follow the command sent; the first good sample "
    "restarts the PID bumplessly from the command sent"
)


@dataclass(frozen=True)
class ControllerRecord:
    """Everything a ctl.json holds of a controller: its validated configuration, the target it
    was designed for (Hz, damping; None for gains not designed from one), the structure's
    options and, from ``structure="auto"``, the record of the choice; the gains as they were
    given (a continuous KbPid / ParallelPid, or the DiscretePid) and the kernel parameters the
    controller runs, by name."""

    config: cf.ControllerConfig
    target: tuple[float, float] | None
    structure_options: dict
    structure_choice: dict | None
    given_gains: DiscretePid | KbPid | ParallelPid
    coefficients: dict


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------


def _continuous_gains(rec: ControllerRecord) -> tuple[KbPid | None, ParallelPid | None]:
    """The continuous gains a file states beside the discrete ones: the design (7) of the
    target, or the continuous PID the controller was given; (None, None) otherwise."""
    cfg = rec.config
    kb = None
    if rec.target is not None and cfg.model is not None:
        kb = tune(cfg.model, *rec.target)
    elif isinstance(rec.given_gains, KbPid):
        kb = rec.given_gains
    elif isinstance(rec.given_gains, ParallelPid):
        kb = rec.given_gains.to_kb()
    return kb, (None if kb is None else kb.to_parallel())


def record_to_dict(rec: ControllerRecord) -> dict:
    """The ctl.json object of ``rec`` (module docstring)."""
    cfg = rec.config
    pid = cfg.pid
    kb, par = _continuous_gains(rec)
    m = cfg.model
    f = cfg.error_filter
    return {
        "format": FORMAT,
        "version": VERSION,
        "structure": cfg.structure,
        "structure_options": dict(rec.structure_options),
        "smith": cfg.smith,
        "plant": None
        if m is None
        else {"freq_hz": m.freq_hz, "zeta": m.zeta, "delay_s": m.delay_s, "gain": m.gain, "convention": "sampled"},
        "target": None if rec.target is None else {"freq_hz": rec.target[0], "zeta": rec.target[1]},
        "dt_s": pid.dt_s,
        "torque_limit_nm": cfg.torque_limit,
        "safe_output_nm": cfg.safe_output,
        "error_limit_nm": cfg.error_limit,
        "input_limit_nm": eq.INPUT_LIMIT_NM,
        "delay_handling": cfg.delay_handling,
        "fault_policy": {
            "safe_output_nm": cfg.safe_output,
            "bits": {str(k): v for k, v in eq.FAULT_BITS.items()},
            "on_fault": _ON_FAULT,
        },
        "gains": {
            "discrete": {"c0": pid.c0, "r_i": pid.r_i, "r_f": pid.r_f, "a": pid.a, "method": pid.method},
            "kb": None if kb is None else {"kb_p": kb.kb_p, "kb_i": kb.kb_i, "kb_d": kb.kb_d, "tf_s": kb.tf_s},
            "parallel": None if par is None else {"kp": par.kp, "ki": par.ki, "kd": par.kd, "tf_s": par.tf_s},
        },
        "filter": f.first.to_dict(),
        "filter_2": f.second.to_dict(),
        "coefficients": rec.coefficients,
        **({} if rec.structure_choice is None else {"structure_choice": rec.structure_choice}),
        **({"filter_source": "given"} if _filter_is_given(rec) else {}),
    }


def controller_to_dict(ctl) -> dict:
    """The ctl.json object of a controller (anything with ``record()``, e.g. a
    :class:`rdht.control.controller.TorqueController`)."""
    return record_to_dict(ctl.record())


def _filter_is_given(rec: ControllerRecord) -> bool:
    """True when F(z) is not its structure's design (an ``error_filter`` passed explicitly, or a
    version 1 file's F, which followed an earlier rule): the file then says so, and loading
    checks that F rather than comparing it with the design."""
    cfg = rec.config
    try:
        _check_filter(cfg.error_filter, cfg.structure, cfg.model, cfg.pid, cfg.pid.dt_s, dict(rec.structure_options))
    except InputError:
        return True
    return False


def write_record(path, rec: ControllerRecord) -> None:
    """Write ``rec`` as ctl.json, atomically; a controller its file could not load again (a
    "smith" structure with an F other than the identity) is refused before anything is written."""
    cfg = rec.config
    if cfg.structure == "smith" and not (cfg.error_filter.first.is_identity and cfg.error_filter.second.is_identity):
        raise InputError(
            'cannot save a "smith" controller whose F(z) is not the identity: ctl.json ties F to the '
            'structure; use structure="filtered_smith" for an error_filter of your own'
        )
    text = json.dumps(record_to_dict(rec), indent=2, allow_nan=False) + "\n"
    write_text_atomic(path, text)


def save_controller(ctl, path) -> None:
    """Write a controller (anything with ``record()``) as ctl.json, atomically (:func:`write_record`)."""
    write_record(path, ctl.record())


# ---------------------------------------------------------------------------------------------
# reading: each step checks one part of the file, in the order of the schema
# ---------------------------------------------------------------------------------------------


def _num(d: dict, key: str, where: str) -> float:
    if key not in d:
        raise InputError(f'"{where}{key}" is missing')
    return _files.json_number(d[key], f'"{where}{key}"')


def _obj(d: dict, key: str, nullable: bool = False):
    if key not in d:
        raise InputError(f'"{key}" is missing')
    v = d[key]
    if v is None and nullable:
        return None
    if not isinstance(v, dict):
        raise InputError(f'"{key}" must be an object{" or null" if nullable else ""}, got {v!r}')
    return v


def _read_header(d) -> tuple[int, str, bool]:
    """(version, structure, smith) of a file, each checked."""
    if not isinstance(d, dict):
        raise InputError("the top level must be a JSON object")
    if d.get("format") != FORMAT:
        raise InputError(f'"format" must be "{FORMAT}", got {d.get("format")!r}')
    version = d.get("version")
    if type(version) is not int or version not in READS_VERSIONS:
        raise InputError(f'"version" {version!r} is not supported (this rdht reads versions {READS_VERSIONS})')
    structure = d.get("structure")
    if structure not in STRUCTURES:
        raise InputError(f'"structure" {structure!r} is not known to this rdht (known: {tuple(STRUCTURES)})')
    smith = d.get("smith")
    if not isinstance(smith, bool):
        raise InputError(f'"smith" must be true or false, got {smith!r}')
    return version, structure, smith


def _read_plant(d: dict) -> PlantModel | None:
    p = _obj(d, "plant", nullable=True)
    if p is None:
        return None
    if p.get("convention") != "sampled":
        raise InputError(f'"plant.convention" must be "sampled" (the predictor\'s), got {p.get("convention")!r}')
    return PlantModel(**{k: _num(p, k, "plant.") for k in ("freq_hz", "zeta", "delay_s", "gain")})


def _read_pid(d: dict, dt: float, target, model) -> DiscretePid:
    """The discrete gains; a stated target needs the exact design of a plant."""
    g = _obj(d, "gains")
    gd = g.get("discrete")
    if not isinstance(gd, dict):
        raise InputError('"gains.discrete" must be an object')
    method = gd.get("method", "custom")
    if method not in METHODS:
        raise InputError(f'"gains.discrete.method" must be one of {METHODS}, got {method!r}')
    if target is not None and (method != "exact" or model is None):
        # a stated target is a promise that the gains are its design: only the exact design is
        raise InputError(
            f'"target" is stated, but the gains are not its design (method {method!r}'
            f"{'' if model is not None else ', no plant'}): a file with a target holds the exact design of "
            'its plant (method "exact"); custom gains state "target": null'
        )
    return DiscretePid(
        c0=_num(gd, "c0", "gains.discrete."),
        r_i=_num(gd, "r_i", "gains.discrete."),
        r_f=_num(gd, "r_f", "gains.discrete."),
        a=_num(gd, "a", "gains.discrete."),
        dt_s=dt,
        method=method,
    )


def _read_section(d: dict, name: str) -> Biquad:
    sec = _obj(d, name)
    extra = set(sec) - set(_FILTER_KEYS)
    if extra:
        raise InputError(f'"{name}" has unknown entries {sorted(extra)}')
    return Biquad(**{k: _num(sec, k, name + ".") for k in _FILTER_KEYS})


def _read_filter(d: dict, version: int) -> ErrorFilter:
    """F's two sections (version 1: one, the second the identity)."""
    first = _read_section(d, "filter")
    second = Biquad()
    if version >= 2:
        second = _read_section(d, "filter_2")
    elif "filter_2" in d:
        raise InputError('"filter_2" is not part of version 1')
    return ErrorFilter(first=first, second=second)


def _structure_options(d: dict, version: int, structure: str, model, pid, dt: float) -> dict:
    """The options the structure's F(z) was designed with (what retune designs it with again);
    version 1 files have none (the defaults)."""
    if version < 2:
        if "structure_options" in d:
            raise InputError('"structure_options" is not part of version 1')
        return {}
    opts = _obj(d, "structure_options")
    for k, v in opts.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f'"structure_options.{k}" must be a finite number, got {v!r}')
    opts = {k: float(v) for k, v in opts.items()}
    if opts and (structure == "smith" or model is None):
        raise InputError(f'"structure_options" must be empty for structure {structure!r}, got {sorted(opts)}')
    if opts:
        try:  # the options are the design's own: checked by designing with them
            STRUCTURES[structure](model, pid, dt, **opts)
        except ValueError as exc:
            raise InputError(f'"structure_options": {exc}') from None
    return opts


def _check_filter_source(d: dict, version: int, filt: ErrorFilter, structure: str, model, pid, dt, options) -> None:
    """F is the structure's design, or (``"filter_source": "given"``) an F of the user's."""
    given = d.get("filter_source", "design")
    if given not in ("design", "given") or (given == "given" and version < 2):
        raise InputError(f'"filter_source" must be "given" (version 2) when present, got {given!r}')
    if given == "given":  # an F chosen by the user: any stable F (Biquad checks) but not for smith
        _check_given_filter(filt, structure)
    elif structure == "smith" or version >= 2:  # version 1's filtered F followed an earlier design rule
        _check_filter(filt, structure, model, pid, dt, options)


def _read_config(d: dict, version: int, structure: str, smith: bool, model, pid, filt) -> cf.ControllerConfig:
    """The configuration, with the checks a controller built from it makes."""
    dt = pid.dt_s
    if _num(d, "input_limit_nm", "") != eq.INPUT_LIMIT_NM:
        raise InputError(f'"input_limit_nm" must be {eq.INPUT_LIMIT_NM:g} in version {version}')
    torque_limit = _num(d, "torque_limit_nm", "")
    safe_output = _num(d, "safe_output_nm", "")
    error_limit = _num(d, "error_limit_nm", "")
    cf.check_sampling(dt, model.delay_s if (smith and model is not None) else 0.0)
    return cf.ControllerConfig(
        pid=pid,
        model=model,
        smith=smith,
        torque_limit=torque_limit,
        safe_output=safe_output,
        error_limit=error_limit,
        delay_handling=d.get("delay_handling"),
        structure=structure,
        error_filter=filt,
    )


def _read_choice(d: dict) -> dict | None:
    """What structure="auto" chose and why: a record, not a design input."""
    if "structure_choice" not in d:
        return None
    if not isinstance(d["structure_choice"], dict):
        raise InputError(f'"structure_choice" must be an object, got {d["structure_choice"]!r}')
    return d["structure_choice"]


def _check_fault_policy(d: dict, cfg: cf.ControllerConfig) -> None:
    fp = _obj(d, "fault_policy")
    if _num(fp, "safe_output_nm", "fault_policy.") != cfg.safe_output:
        raise InputError(
            f'"fault_policy.safe_output_nm" = {fp["safe_output_nm"]!r} differs from "safe_output_nm" = '
            f"{cfg.safe_output!r}; the file was edited or is corrupt"
        )


def _check_target_design(target, cfg: cf.ControllerConfig) -> None:
    """A stated target's gains are its exact design, to :data:`COEFF_RTOL`."""
    model, pid = cfg.model, cfg.pid
    if target is None or model is None or pid.method != "exact":
        return
    dt = pid.dt_s
    designed = cf.tune_target(model, *cf.check_target(model, *target, dt), dt)
    for name in ("c0", "r_i", "r_f", "a"):
        v, want = getattr(pid, name), getattr(designed, name)
        if not abs(v - want) <= COEFF_RTOL * max(1.0, abs(want)):
            raise InputError(
                f'"gains.discrete.{name}" = {v!r} is not the design for the "target" it states '
                f"({want!r}); the file was edited or is corrupt"
            )


def _read_coefficients(d: dict, version: int, mine: dict) -> dict:
    """The stored kernel parameters, each checked against the design's ``mine``; these exact
    numbers are what the loaded controller runs."""
    stored = _obj(d, "coefficients")
    if version == 1:
        if set(_V1_DEFAULTS) & set(stored):
            raise InputError(f'"coefficients" of version 1 have no entries {sorted(_V1_DEFAULTS)}')
        stored = {**stored, **_V1_DEFAULTS}
    coeffs = {}
    for name in eq.PARAMS:
        if name in ("d", "nb"):
            v = stored.get(name)
            if isinstance(v, bool) or not isinstance(v, int) or v != mine[name]:
                raise InputError(f'"coefficients.{name}" must be the integer {mine[name]} for this design, got {v!r}')
            coeffs[name] = v
            continue
        v = _num(stored, name, "coefficients.")
        if not abs(v - mine[name]) <= COEFF_RTOL * max(1.0, abs(mine[name])):
            raise InputError(
                f'"coefficients.{name}" = {v!r} does not match the design it describes '
                f"({mine[name]!r}); the file was edited or is corrupt"
            )
        coeffs[name] = v
    extra = set(stored) - set(eq.PARAMS)
    if extra:
        raise InputError(f'"coefficients" has unknown entries {sorted(extra)}')
    return coeffs


def record_from_dict(d) -> ControllerRecord:
    """The :class:`ControllerRecord` of a ctl.json object; InputError (one sentence naming the
    field) on anything the writer would not have written."""
    version, structure, smith = _read_header(d)
    model = _read_plant(d)
    t = _obj(d, "target", nullable=True)
    target = None if t is None else (_num(t, "freq_hz", "target."), _num(t, "zeta", "target."))
    dt = _num(d, "dt_s", "")
    pid = _read_pid(d, dt, target, model)
    filt = _read_filter(d, version)
    options = _structure_options(d, version, structure, model, pid, dt)
    _check_filter_source(d, version, filt, structure, model, pid, dt, options)
    cfg = _read_config(d, version, structure, smith, model, pid, filt)
    choice = _read_choice(d)
    _check_fault_policy(d, cfg)
    _check_target_design(target, cfg)
    mine = cfg.coefficients()
    rec = ControllerRecord(cfg, target, options, choice, pid, mine)
    coeffs = _read_coefficients(d, version, mine)
    # the writer's own keys, so a key added to it is known here too
    unknown = sorted(set(d) - set(record_to_dict(rec)))
    if unknown:
        raise InputError(f"unknown top-level keys {unknown}; the file was edited or is corrupt")
    return ControllerRecord(cfg, target, options, choice, pid, coeffs)


def _check_given_filter(filt, structure: str) -> None:
    """A ``"filter_source": "given"`` F: never for "smith" (whose F is the identity), and with a
    non-zero gain at z = 1 in each section (an F that is 0 there takes the measurement out of the
    loop at low frequencies: the setpoint would never be reached under a model error)."""
    if structure == "smith":
        raise InputError('"filter_source": "given" is not allowed for structure "smith", whose F(z) is the identity')
    for name, sec in (("filter", filt.first), ("filter_2", filt.second)):
        if sec.b0 + sec.b1 + sec.b2 == 0.0:
            raise InputError(
                f'"{name}" has zero gain at z = 1 (b0 + b1 + b2 = 0): the measurement would leave the loop; '
                "the file was edited or is corrupt"
            )


def _check_filter(filt, structure: str, model, pid, dt: float, options: dict) -> None:
    """F(z) is the structure's: the identity for "smith" (and without a plant, which no other F
    can be designed from), else the design from the plant, the PID and the options. An edited
    F (b0 = 0 makes the measurement vanish from the loop) is refused."""
    if structure == "smith" or model is None:
        want, what = ErrorFilter(), "the identity"
    else:
        try:
            want = ErrorFilter.of(STRUCTURES[structure](model, pid, dt, **options))
        except ValueError as exc:
            raise InputError(
                f"structure {structure!r} has no filter F(z) for this plant and these gains ({exc})"
            ) from None
        what = "its design from the plant and the gains"
    for name, have, sec in (("filter", filt.first, want.first), ("filter_2", filt.second, want.second)):
        for k, w in sec.to_dict().items():
            v = getattr(have, k)
            if not abs(v - w) <= COEFF_RTOL * max(1.0, abs(w)):
                raise InputError(
                    f'"{name}.{k}" = {v!r} is not the F(z) of structure {structure!r} ({w!r}: {what}); '
                    "the file was edited or is corrupt"
                )


def read_record(path) -> ControllerRecord:
    """Read a ctl.json; any problem is one InputError sentence naming the file and the field."""
    return _files.read_json_as(path, "controller file", _MAX_BYTES, "a ctl.json is a few kB", record_from_dict)
