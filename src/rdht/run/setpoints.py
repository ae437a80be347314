"""Setpoint SPECs of ``rdht run``, precomputed into one array per run (nothing computed per
sample): ``step:AMPL[@T0]``, ``sine:FREQ_HZ:AMPL[:BIAS]``, ``chirp:F0:F1:AMPL[:BIAS]``,
``file:PATH.csv``. Values in Nm, times in s, frequencies in Hz."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from rdht._validate import InputError

SPEC_FORMS = "step:AMPL[@T0], sine:FREQ_HZ:AMPL[:BIAS], chirp:F0:F1:AMPL[:BIAS] or file:PATH.csv"


@dataclass(frozen=True)
class Setpoint:
    """A setpoint sampled at ``dt_s``: ``values[k]`` at t = k dt (Nm)."""

    spec: str
    kind: str
    values: np.ndarray
    dt_s: float

    @property
    def duration_s(self) -> float:
        """The run's length: samples times the sample period, s."""
        return self.values.size * self.dt_s


def _numbers(spec: str, fields: list[str], names: tuple[str, ...]) -> list[float]:
    out = []
    for name, text in zip(names, fields, strict=False):
        try:
            x = float(text)
        except ValueError:
            raise InputError(
                f"setpoint {spec!r}: {name} must be a number, got {text!r} (forms: {SPEC_FORMS})"
            ) from None
        if not math.isfinite(x):
            raise InputError(f"setpoint {spec!r}: {name} must be finite, got {text!r}")
        out.append(x)
    return out


def _n_samples(spec: str, duration_s: float | None, dt_s: float) -> int:
    if duration_s is None:
        raise InputError(f"setpoint {spec!r} needs a duration")
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise InputError(f"duration must be a finite number of seconds > 0, got {duration_s!r}")
    from rdht.ident.excitation import MAX_SAMPLES

    if duration_s / dt_s > MAX_SAMPLES:  # the setpoint is precomputed: bound it before allocating
        raise InputError(
            f"duration {duration_s:g} s at {dt_s:g} s per sample gives {duration_s / dt_s:.3g} samples, "
            f"more than the limit of {MAX_SAMPLES:,} ({MAX_SAMPLES * dt_s:.4g} s)"
        )
    n = round(duration_s / dt_s)
    if n < 2:
        raise InputError(f"duration {duration_s!r} s gives fewer than 2 samples at {dt_s!r} s")
    return n


def _read_file(spec: str, path: str, duration_s: float | None, dt_s: float) -> np.ndarray:
    from rdht.ident.io import read_columns

    cols = read_columns(path)
    value_names = [c for c in cols if c != "t"]
    if "setpoint" in cols:
        name = "setpoint"
    elif len(value_names) == 1:
        name = value_names[0]
    else:
        raise InputError(
            f"{path}: a setpoint file needs a column 'setpoint' or exactly one column besides 't', "
            f"has {', '.join(cols) or 'none'}"
        )
    v = cols[name]
    bad = np.nonzero(~np.isfinite(v))[0]
    if bad.size:
        raise InputError(f"{path}: column {name!r} has a non-finite value at data row {bad[0] + 1}")
    if "t" in cols:
        t = cols["t"]
        if t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
            raise InputError(f"{path}: column 't' must be finite and increasing")
        span = float(t[-1] - t[0]) + dt_s
    else:  # one value per sample period
        t = None
        span = v.size * dt_s
    if duration_s is None:
        duration_s = span
    elif duration_s > span * (1 + 1e-9):
        raise InputError(f"{path}: the setpoint file covers {span:g} s, the run asks for {duration_s:g} s")
    n = _n_samples(spec, duration_s, dt_s)
    if t is None:
        return v[:n].copy()
    return np.interp(t[0] + np.arange(n) * dt_s, t, v)  # linear between the file's samples


def parse_setpoint(spec: str, duration_s: float | None, dt_s: float) -> Setpoint:
    """The setpoint of ``spec`` over ``duration_s`` (s) at ``dt_s`` (s).

    ``step:AMPL[@T0]`` is 0 before T0 (default 0) and AMPL from T0 on;
    ``sine:FREQ_HZ:AMPL[:BIAS]`` is BIAS + AMPL sin(2 pi FREQ t);
    ``chirp:F0:F1:AMPL[:BIAS]`` is the linear chirp of :func:`rdht.ident.excitation.chirp`
    sweeping F0 to F1 over the whole duration; ``file:PATH.csv`` reads a CSV with a header:
    the column ``setpoint`` (or its only column besides ``t``), linearly interpolated on the
    sample grid when it has a time column ``t`` (s), one value per sample otherwise; the
    duration defaults to the file's.
    """
    if not (dt_s > 0 and math.isfinite(dt_s)):
        raise InputError(f"dt_s must be a finite number > 0, got {dt_s!r}")
    kind, sep, rest = str(spec).partition(":")
    if not sep or not rest:
        raise InputError(f"setpoint {spec!r} is not one of {SPEC_FORMS}")
    if kind == "file":
        path = os.path.expanduser(rest)
        return Setpoint(spec, kind, _read_file(spec, path, duration_s, dt_s), dt_s)
    fields = rest.split(":")
    if kind == "step":
        if len(fields) != 1:
            raise InputError(f"setpoint {spec!r}: the form is step:AMPL[@T0]")
        ampl_text, at, t0_text = fields[0].partition("@")
        if at and not t0_text:
            raise InputError(f"setpoint {spec!r}: T0 after '@' is missing (the form is step:AMPL[@T0])")
        ampl, t0 = _numbers(spec, [ampl_text, t0_text or "0"], ("AMPL", "T0"))
        if t0 < 0:
            raise InputError(f"setpoint {spec!r}: T0 must be >= 0 s, got {t0!r}")
        n = _n_samples(spec, duration_s, dt_s)
        if t0 >= n * dt_s:
            raise InputError(
                f"setpoint {spec!r}: T0 = {t0:g} s is not before the end of the {n * dt_s:g} s run, "
                f"so the step would never happen"
            )
        t = np.arange(n) * dt_s
        return Setpoint(spec, kind, np.where(t >= t0 - 1e-9 * dt_s, ampl, 0.0), dt_s)
    nyquist = 0.5 / dt_s
    if kind == "sine":
        if len(fields) not in (2, 3):
            raise InputError(f"setpoint {spec!r}: the form is sine:FREQ_HZ:AMPL[:BIAS]")
        freq, ampl, bias = _numbers(spec, fields + ["0"] * (3 - len(fields)), ("FREQ_HZ", "AMPL", "BIAS"))
        if not (0 <= freq < nyquist):
            raise InputError(f"setpoint {spec!r}: FREQ_HZ must lie in [0, {nyquist:g}) Hz, got {freq!r}")
        n = _n_samples(spec, duration_s, dt_s)
        t = np.arange(n) * dt_s
        return Setpoint(spec, kind, bias + ampl * np.sin(2 * np.pi * freq * t), dt_s)
    if kind == "chirp":
        if len(fields) not in (3, 4):
            raise InputError(f"setpoint {spec!r}: the form is chirp:F0:F1:AMPL[:BIAS]")
        f0, f1, ampl, bias = _numbers(spec, fields + ["0"] * (4 - len(fields)), ("F0", "F1", "AMPL", "BIAS"))
        n = _n_samples(spec, duration_s, dt_s)
        from rdht.ident.excitation import chirp

        try:
            ex = chirp(f0, f1, n * dt_s, ampl, bias=bias, fs_hz=1.0 / dt_s)
        except ValueError as exc:
            raise InputError(f"setpoint {spec!r}: {exc}") from None
        return Setpoint(spec, kind, ex.value[:n].copy(), dt_s)
    raise InputError(f"setpoint {spec!r}: unknown kind {kind!r}; use {SPEC_FORMS}")
