"""Excitation signals for identification and setpoint tests: linear chirp, step, sine.

Each is a frozen :class:`Excitation` (time in s, value in Nm) that can be written as CSV so a
user can play it on their own rig. Every CSV the tool writes goes through :func:`write_columns`:
atomic, finite values only, and the units of its columns in a sidecar ``<file>.units.json``
(the CSV itself stays a plain header + numbers table that any reader loads).
"""

from __future__ import annotations

import csv
import json
import os
import re
from dataclasses import dataclass

import numpy as np

from rdht import _files, _validate
from rdht._validate import InputError
from rdht.model.constants import SAMPLE_PERIOD_S

MAX_SAMPLES = 10_000_000  # 2.8 h at 1 kHz, 80 MB per signal: beyond it, ask for less


@dataclass(frozen=True)
class Excitation:
    """A sampled excitation: ``t_s`` (s) and ``value`` (Nm), with a description."""

    t_s: np.ndarray
    value: np.ndarray
    kind: str
    description: dict

    @property
    def fs_hz(self) -> float:
        """Sample rate, Hz (NaN for fewer than two samples)."""
        return 1.0 / (self.t_s[1] - self.t_s[0]) if self.t_s.size > 1 else float("nan")

    def to_csv(self, path: str | os.PathLike, column: str = "T_d") -> None:
        """Write ``t,<column>`` with a header (t in s, the value in Nm), atomically, with the
        units sidecar of :func:`write_columns`."""
        if not isinstance(column, str) or not column.strip() or column == "t" or column != column.strip():
            raise InputError(
                f"column must be a non-empty name without surrounding spaces, other than the time "
                f"column 't', got {column!r}"
            )
        write_columns(path, {"t": self.t_s, column: self.value}, units={"t": "s", column: "Nm"})


# units of the column names the tool writes; a name ending in a unit suffix carries its unit
KNOWN_UNITS = {
    "t": "s",
    "T_d": "Nm",
    "T_p": "Nm",
    "T_o": "Nm",
    "T_m": "Nm",
    "T_sp": "Nm",
    "T_p_true": "Nm",
    "T_o_true": "Nm",
    "p_A": "bar",
    "p_B": "bar",
    "theta_m": "rad",
    "theta_o": "rad",
    "re": "1",
    "im": "1",
    "coherence": "1",
    "mag": "1",
}
_SUFFIX_UNITS = {
    "s": "s",
    "ms": "ms",
    "hz": "Hz",
    "nm": "Nm",
    "deg": "deg",
    "db": "dB",
    "rad": "rad",
    "bar": "bar",
    "pa": "Pa",
    "m": "m",
    "cm": "cm",
}


def column_units(names, units: dict | None = None) -> dict:
    """Units of the columns ``names``: ``units`` first, then :data:`KNOWN_UNITS`, then a unit
    suffix of the name (``freq_hz`` -> Hz); None when unknown."""
    units = dict(units or {})
    out = {}
    for n in names:
        if n in units:
            out[n] = units[n]
        elif n in KNOWN_UNITS:
            out[n] = KNOWN_UNITS[n]
        else:
            m = re.search(r"_([A-Za-z]+)$", n)
            out[n] = _SUFFIX_UNITS.get(m.group(1).lower()) if m else None
    return out


def units_path(path: str | os.PathLike) -> str:
    """The sidecar that holds the units of the CSV ``path``: ``<path>.units.json``."""
    return os.fspath(path) + ".units.json"


def write_columns(path: str | os.PathLike, columns: dict[str, np.ndarray], units: dict | None = None) -> None:
    """Write named equal-length columns as CSV with a header, atomically (a unique temporary
    file in the target directory, then a rename), and their units to ``<path>.units.json``.

    Parameters
    ----------
    path : str
        CSV file to write.
    columns : dict of name -> 1-D array
        Finite values, all of one length.
    units : dict of name -> str, optional
        Units of the columns (default: :func:`column_units` of the names).
    """
    path = os.fspath(path)
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    bad = np.nonzero(~np.isfinite(data))
    if bad[0].size:
        raise InputError(
            f"cannot write {path}: column {names[bad[1][0]]!r} has a non-finite value "
            f"({float(data[bad[0][0], bad[1][0]])!r}) at data row {bad[0][0] + 1}"
        )
    meta = {"format": "rdht-units", "version": 1, "file": os.path.basename(path), "units": column_units(names, units)}
    # the sidecar first: when the CSV is there, its units are too
    _files.write_text(units_path(path), json.dumps(meta, indent=2) + "\n")
    with _files.atomic_write(path, "w", newline="") as fh:
        csv.writer(fh).writerow(names)
        # each number as repr(float), the shortest text that reads back to it, in the rows
        # csv.writer would write (finite numbers need no quoting), joined at C speed
        fh.writelines(",".join(map(repr, row)) + "\r\n" for row in data.tolist())


def _time(duration_s: float, fs_hz: float) -> np.ndarray:
    duration_s = _validate.positive("duration_s", duration_s)
    fs_hz = _validate.positive("fs_hz", fs_hz)
    n = duration_s * fs_hz
    if n > MAX_SAMPLES:
        raise InputError(
            f"duration_s * fs_hz = {duration_s:g} s * {fs_hz:g} Hz gives {n:.3g} samples; "
            f"the limit is {MAX_SAMPLES:,} ({MAX_SAMPLES / fs_hz:.4g} s at this rate)"
        )
    n = int(round(n))
    if n < 2:
        raise InputError(f"duration_s * fs_hz must give at least 2 samples, got {n}")
    return np.arange(n) / fs_hz


def chirp(
    f0_hz: float,
    f1_hz: float,
    duration_s: float,
    amplitude: float,
    bias: float = 0.0,
    fs_hz: float = 1.0 / SAMPLE_PERIOD_S,
) -> Excitation:
    """Linear chirp bias + amplitude * sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T))).

    Parameters
    ----------
    f0_hz, f1_hz : float
        Start and end frequency, Hz, >= 0 and below fs/2.
    duration_s : float
        Length, s.
    amplitude : float
        Amplitude, Nm, > 0.
    bias : float
        Constant offset, Nm.
    fs_hz : float
        Sample rate, Hz (default 1000).
    """
    t = _time(duration_s, fs_hz)
    f0_hz = _validate.non_negative("f0_hz", f0_hz)
    f1_hz = _validate.non_negative("f1_hz", f1_hz)
    _below_nyquist("f0_hz", f0_hz, fs_hz)
    _below_nyquist("f1_hz", f1_hz, fs_hz)
    amplitude = _validate.positive("amplitude", amplitude)
    bias = _bias(amplitude, bias)
    from scipy import signal  # here: rdht run and serve-twin use this module without scipy

    # phase -90 deg: the chirp starts at zero (no step at t = 0)
    u = bias + amplitude * signal.chirp(t, f0=f0_hz, t1=t[-1], f1=f1_hz, method="linear", phi=-90.0)
    return Excitation(
        t,
        u,
        "chirp",
        dict(f0_hz=f0_hz, f1_hz=f1_hz, duration_s=duration_s, amplitude=amplitude, bias=bias, fs_hz=fs_hz),
    )


def _bias(amplitude: float, bias: float) -> float:
    """``bias`` checked finite, and the signal's peak bounded: 1e150 Nm is beyond any bench, and
    the bound keeps the signal (and its spectra) finite."""
    bias = _validate.finite("bias", bias)
    if not (abs(bias) + abs(amplitude) <= 1e150):
        raise InputError(
            f"|bias| + |amplitude| must be at most 1e150 Nm so the signal and its spectra stay "
            f"finite, got bias {bias:g} and amplitude {amplitude:g}"
        )
    return bias


def _below_nyquist(name: str, freq_hz: float, fs_hz: float) -> None:
    if freq_hz >= fs_hz / 2:
        raise InputError(f"{name} must be below the Nyquist frequency {fs_hz / 2:g} Hz, got {freq_hz!r}")


def step(
    amplitude: float, duration_s: float, t_step_s: float = 0.0, bias: float = 0.0, fs_hz: float = 1.0 / SAMPLE_PERIOD_S
) -> Excitation:
    """Step from ``bias`` to ``bias + amplitude`` at ``t_step_s``."""
    t = _time(duration_s, fs_hz)
    amplitude = _validate.finite("amplitude", amplitude)
    t_step_s = _validate.non_negative("t_step_s", t_step_s)
    bias = _bias(amplitude, bias)
    u = bias + amplitude * (t >= t_step_s - 1e-12)
    return Excitation(
        t, u, "step", dict(amplitude=amplitude, t_step_s=t_step_s, bias=bias, duration_s=duration_s, fs_hz=fs_hz)
    )


def sine(
    amplitude: float, freq_hz: float, duration_s: float, bias: float = 0.0, fs_hz: float = 1.0 / SAMPLE_PERIOD_S
) -> Excitation:
    """bias + amplitude sin(2 pi f t)."""
    t = _time(duration_s, fs_hz)
    amplitude = _validate.finite("amplitude", amplitude)
    freq_hz = _validate.positive("freq_hz", freq_hz)
    bias = _bias(amplitude, bias)
    _below_nyquist("freq_hz", freq_hz, fs_hz)
    u = bias + amplitude * np.sin(2 * np.pi * freq_hz * t)
    return Excitation(
        t, u, "sine", dict(amplitude=amplitude, freq_hz=freq_hz, bias=bias, duration_s=duration_s, fs_hz=fs_hz)
    )
