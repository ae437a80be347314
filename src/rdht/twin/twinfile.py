"""twin.json: the twin's physical parameters in a versioned file.

A twin file is a JSON object::

    {"format": "rdht-twin", "version": 1,
     "motor": {...}, "transmission": {...}, "output": {...}, "sensors": {...},
     "sample_period_s": 0.001, "substeps": 4,
     "calibration": {...}}

Each group holds fields of :class:`~rdht.twin.params.MotorParams`, ``TransmissionParams``,
``OutputParams`` and ``SensorParams`` by their names (SI units, as in the names). A field left
out keeps the paper bench's value, so a file may hold only what differs from the paper's bench.
Unknown keys, non-numbers, non-finite values and values outside the physical range of
:data:`rdht.twin.params.RANGES` are refused with one sentence. ``calibration`` (optional,
written by ``rdht twin calibrate``) holds the fit's standard errors and notes; it is kept as
information and does not change the parameters.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import fields, replace

from rdht import _files
from rdht._validate import InputError

from .params import RANGES, TwinParams, paper_bench

FORMAT = "rdht-twin"
VERSION = 1
GROUPS = ("motor", "transmission", "output", "sensors")
TOP_FIELDS = ("sample_period_s", "substeps")
INT_FIELDS = (
    "transmission.line_segments_min",
    "sensors.pressure_bits",
    "sensors.load_cell_bits",
    "sensors.encoder_bits",
    "substeps",
)
MAX_CHARS = 1_000_000  # a twin file is a few kB; a calibration's notes add little


def to_dict(params: TwinParams, calibration: dict | None = None) -> dict:
    """The twin file's content for ``params`` (every field written out)."""
    d = {"format": FORMAT, "version": VERSION}
    for g in GROUPS:
        obj = getattr(params, g)
        d[g] = {f.name: getattr(obj, f.name) for f in fields(obj)}
    for name in TOP_FIELDS:
        d[name] = getattr(params, name)
    if calibration is not None:
        d["calibration"] = calibration
    return d


def _value(key: str, v, where: str):
    lo, hi, source = RANGES[key]
    if key in INT_FIELDS:
        if isinstance(v, bool) or not isinstance(v, int):
            raise InputError(f"{where}: {key} must be an integer, got {v!r:.60}")
    elif isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{where}: {key} must be a number, got {v!r:.60}")
    if not math.isfinite(v):
        raise InputError(f"{where}: {key} must be finite, got {v!r}")
    if not (lo <= v <= hi):
        raise InputError(f"{where}: {key} = {v!r} lies outside its physical range [{lo:g}, {hi:g}] ({source})")
    return v if key in INT_FIELDS else float(v)


def from_dict(d, where: str = "twin file") -> TwinParams:
    """Parameters from a twin file's content (see the module docstring); ``where`` names the
    file in messages."""
    if not isinstance(d, dict):
        raise InputError(f"{where}: must hold a JSON object, got {type(d).__name__}")
    if d.get("format") != FORMAT:
        raise InputError(f"{where}: format must be {FORMAT!r}, got {d.get('format')!r}")
    if d.get("version") != VERSION:
        raise InputError(f"{where}: version {d.get('version')!r} is not supported (this rdht reads {VERSION})")
    known = {"format", "version", "calibration", *GROUPS, *TOP_FIELDS}
    unknown = sorted(set(d) - known)
    if unknown:
        raise InputError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
    base = paper_bench()
    changes = {}
    for g in GROUPS:
        part = d.get(g, {})
        if not isinstance(part, dict):
            raise InputError(f"{where}: {g} must be a JSON object, got {type(part).__name__}")
        names = {f.name for f in fields(getattr(base, g))}
        bad = sorted(set(part) - names)
        if bad:
            raise InputError(
                f"{where}: unknown key {g}.{bad[0]!r} (see rdht.twin.params.{type(getattr(base, g)).__name__})"
            )
        vals = {k: _value(f"{g}.{k}", v, where) for k, v in part.items()}
        changes[g] = replace(getattr(base, g), **vals)
    for name in TOP_FIELDS:
        if name in d:
            changes[name] = _value(name, d[name], where)
    if "calibration" in d and not isinstance(d["calibration"], dict):
        raise InputError(f"{where}: calibration must be a JSON object, got {type(d['calibration']).__name__}")
    try:
        return replace(base, **changes)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def load(path: str | os.PathLike) -> TwinParams:
    """Read a twin file (see the module docstring)."""
    d = _files.read_json(path, "twin file", MAX_CHARS, "a twin file is a few kB")
    return from_dict(d, f"twin file {os.fspath(path)}")


def calibration_of(path: str | os.PathLike) -> dict | None:
    """The ``calibration`` object of a twin file, or None."""
    d = _files.read_json(path, "twin file", MAX_CHARS, "a twin file is a few kB")
    return d.get("calibration") if isinstance(d, dict) else None


def save(path: str | os.PathLike, params: TwinParams, calibration: dict | None = None) -> None:
    """Write ``params`` (and a calibration's record) as a twin file, atomically."""
    _files.write_text(path, json.dumps(to_dict(params, calibration), indent=1, allow_nan=False) + "\n")
