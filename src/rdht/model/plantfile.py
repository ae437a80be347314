"""plant.json: an identified plant carried from ``rdht identify`` to ``rdht tune`` and
``rdht robust`` without retyping a number, guessing the delay convention or re-reading a log.

Schema (version 2)::

    {"format": "rdht-plant", "version": 2,
     "model": {"freq_hz": f, "zeta": f, "delay_s": f, "gain": f},
     "convention": "sampled" | "continuous",
     "sample_period_s": f,     # the log's sample period (required for "sampled")
     "std": {"freq_hz": f, "zeta": f, "delay_s": f, "gain": f},
     "fit": {"band_hz": [lo, hi], "residual_std": f, "fit_quality": "good" | "poor",
             "reasons": [str, ...], "n_points": int},
     "source": {"path": str, "input": str, "output": str, "sha256": str,
                "time_column": str | null, "fs_hz": f | null, "fill_gaps": bool},
     "frf": {"band_hz": [lo, hi], "sample_period_s": f | null,
             "freq_hz": [f, ...], "re": [f, ...], "im": [f, ...],
             "coherence": [f | null, ...], "n_averages": [int, ...]} | null}

``frf`` is the measured frequency response the certificate of a design is computed from
(:mod:`rdht.control.robust`): the H1 estimate with its coherence and the spectral averages
behind each point, so the file stands on its own. ``source`` says how the log was read
(provenance only: nothing downstream re-reads it). Version 1 files (no ``frf``, ``source``
without the read settings) still load; their log can only be used after its sha256 has been
checked (:mod:`rdht.workflow`).

Delay conventions: "sampled" is the pure delay of the exactly ZOH-sampled model (what the
predictor and :meth:`PlantModel.discretize` use); "continuous" is the paper's Table I
convention, whose delay includes the zero-order hold's half sample:
``delay_sampled = delay_continuous - dt / 2``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from rdht import _files
from rdht._validate import InputError
from rdht.model.plant import PlantModel

FORMAT = "rdht-plant"
VERSION = 2
#: versions this rdht reads
READS_VERSIONS = (1, 2)
CONVENTIONS = ("sampled", "continuous")
_MODEL_KEYS = ("freq_hz", "zeta", "delay_s", "gain")
_TOP_KEYS = ("format", "version", "model", "convention", "sample_period_s", "std", "fit", "source", "frf")
# a plant.json with an FRF of a few hundred points is ~50 kB; an FRF file's every point kept: more.
# The limit refuses a wrong file before parsing it.
_MAX_BYTES = 32_000_000
# |H| of a measured torque FRF: far inside this range; beyond it, squares and ratios over/underflow
FRF_MAGNITUDE_RANGE = (1e-100, 1e100)


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` to ``path`` through a uniquely named temporary file in the same directory
    and ``os.replace`` (:func:`rdht._files.write_text`): a reader sees the old file or the new
    one, never half of one."""
    _files.write_text(path, text)


def to_sampled_delay(delay_s: float, convention: str, dt_s: float, sample_period_s: float | None = None) -> float:
    """The sampled-convention delay at period ``dt_s`` of a delay given in ``convention``.

    A "sampled" delay belongs to the period it was sampled at (``sample_period_s``): it is
    first taken back to the continuous convention with that period.
    """
    if convention not in CONVENTIONS:
        raise InputError(f"delay convention must be one of {CONVENTIONS}, got {convention!r}")
    cont = delay_s
    if convention == "sampled":
        cont = delay_s + 0.5 * (dt_s if sample_period_s is None else sample_period_s)
    out = cont - 0.5 * dt_s
    if out < -1e-15:
        raise InputError(
            f"a {convention} delay of {float(delay_s):g} s is shorter than half the sample period "
            f"dt={float(dt_s):g} s, so the sampled-convention delay would be negative"
        )
    return round(max(out, 0.0), 15)  # as PlantModel.from_continuous: 3.75 - 0.5 ms is 3.25 ms


@dataclass(frozen=True, eq=False)
class MeasuredFRF:
    """A measured frequency response as plant.json stores it.

    Parameters
    ----------
    freq_hz : array of float
        Frequencies, Hz, > 0 and strictly increasing (at least 4).
    response : array of complex
        H(f), output / input; every magnitude within ``FRF_MAGNITUDE_RANGE``.
    coherence : array of float
        Magnitude-squared coherence in [0, 1], NaN where it was not estimated.
    n_averages : array of int
        Independent spectral averages behind each point, >= 1.
    band_hz : (float, float)
        The band the FRF was kept in, Hz.
    sample_period_s : float or None
        Sample period of the records it was estimated from, s (None for an FRF given as such).

    The attribute names are those of :class:`rdht.ident.frf.FrequencyResponse`, so either can
    be handed to the robustness certificate.
    """

    freq_hz: np.ndarray
    response: np.ndarray
    coherence: np.ndarray
    n_averages: np.ndarray
    band_hz: tuple
    sample_period_s: float | None = None

    def __post_init__(self) -> None:
        f = np.asarray(self.freq_hz, dtype=float)
        h = np.asarray(self.response, dtype=complex)
        if f.ndim != 1 or f.size < 4:
            raise InputError(f"frf.freq_hz must be a list of at least 4 frequencies, got {f.size}")
        for name, a in (("response", h), ("coherence", self.coherence), ("n_averages", self.n_averages)):
            if np.shape(a) != f.shape:
                raise InputError(f"frf.{name} must have one value per frequency ({f.size}), got shape {np.shape(a)}")
        if not (np.all(np.isfinite(f)) and f[0] > 0 and np.all(np.diff(f) > 0)):
            raise InputError("frf.freq_hz must be finite, > 0 and strictly increasing")
        lo, hi = FRF_MAGNITUDE_RANGE
        mag = np.abs(h)
        bad = np.nonzero(~((mag >= lo) & (mag <= hi)))[0]
        if bad.size:
            raise InputError(
                f"frf: |H| = {float(mag[bad[0]]):.3g} at {float(f[bad[0]]):g} Hz is outside "
                f"[{lo:g}, {hi:g}], not a measured response"
            )
        coh = np.asarray(self.coherence, dtype=float)
        if np.any(np.isfinite(coh) & ((coh < 0) | (coh > 1))) or np.any(np.isinf(coh)):
            raise InputError("frf.coherence must lie in [0, 1] (null where not estimated)")
        n = np.asarray(self.n_averages)
        if n.dtype.kind not in "iu" or np.any(n < 1):
            raise InputError("frf.n_averages must be integers >= 1")
        band = tuple(_files.json_number(b, "frf.band_hz") for b in self.band_hz)
        if len(band) != 2 or not (0 <= band[0] < band[1]):
            raise InputError(f"frf.band_hz must be [low, high] with 0 <= low < high, got {list(band)}")
        dt = self.sample_period_s
        if dt is not None:
            dt = _files.json_number(dt, "frf.sample_period_s")
            if not dt > 0:
                raise InputError(f"frf.sample_period_s must be > 0, got {dt:g}")
        for name, value in (("freq_hz", f), ("response", h), ("coherence", coh), ("n_averages", n.astype(int))):
            value = value.copy()
            value.flags.writeable = False
            object.__setattr__(self, name, value)
        object.__setattr__(self, "band_hz", band)
        object.__setattr__(self, "sample_period_s", dt)

    def __eq__(self, other) -> bool:
        if not isinstance(other, MeasuredFRF):
            return NotImplemented
        return (
            self.band_hz == other.band_hz
            and self.sample_period_s == other.sample_period_s
            and all(
                np.array_equal(getattr(self, k), getattr(other, k), equal_nan=k == "coherence")
                for k in ("freq_hz", "response", "coherence", "n_averages")
            )
        )

    __hash__ = None

    def band(self, f_lo_hz: float, f_hi_hz: float) -> MeasuredFRF:
        """The points within [f_lo_hz, f_hi_hz] (fewer than 4: an InputError naming the band)."""
        m = (self.freq_hz >= f_lo_hz) & (self.freq_hz <= f_hi_hz)
        if int(m.sum()) < 4:
            raise InputError(
                f"only {int(m.sum())} stored FRF points lie in {f_lo_hz:g}-{f_hi_hz:g} Hz "
                f"(the FRF covers {self.freq_hz[0]:g}-{self.freq_hz[-1]:g} Hz); at least 4 are needed"
            )
        return MeasuredFRF(
            self.freq_hz[m],
            self.response[m],
            self.coherence[m],
            self.n_averages[m],
            (max(self.band_hz[0], f_lo_hz), min(self.band_hz[1], f_hi_hz)),
            self.sample_period_s,
        )

    def to_dict(self) -> dict:
        """The JSON object of plant.json's ``"frf"`` section (non-finite coherence as null)."""
        return {
            "band_hz": list(self.band_hz),
            "sample_period_s": self.sample_period_s,
            "freq_hz": self.freq_hz.tolist(),
            "re": self.response.real.tolist(),
            "im": self.response.imag.tolist(),
            "coherence": [None if not math.isfinite(c) else c for c in self.coherence.tolist()],
            "n_averages": [int(n) for n in self.n_averages.tolist()],
        }

    @classmethod
    def from_dict(cls, d) -> MeasuredFRF:
        """Read plant.json's ``"frf"`` section, refusing unknown keys and malformed columns."""
        if not isinstance(d, dict):
            raise InputError('"frf" must be an object with band_hz, freq_hz, re, im, coherence, n_averages')
        unknown = sorted(set(d) - {"band_hz", "sample_period_s", "freq_hz", "re", "im", "coherence", "n_averages"})
        if unknown:
            raise InputError(f'"frf" has unknown keys {unknown}')
        cols = {}
        for k in ("freq_hz", "re", "im", "coherence", "n_averages"):
            v = d.get(k)
            if not isinstance(v, list):
                raise InputError(f'"frf.{k}" must be a list')
            cols[k] = v
        n = len(cols["freq_hz"])
        for k, v in cols.items():
            if len(v) != n:
                raise InputError(f'"frf.{k}" has {len(v)} values, "frf.freq_hz" has {n}')
        num = {
            k: [_files.json_number(x, f"frf.{k}[{i}]") for i, x in enumerate(cols[k])] for k in ("freq_hz", "re", "im")
        }
        coh = [
            math.nan if x is None else _files.json_number(x, f"frf.coherence[{i}]")
            for i, x in enumerate(cols["coherence"])
        ]
        navg = []
        for i, x in enumerate(cols["n_averages"]):
            if type(x) is not int:
                raise InputError(f"frf.n_averages[{i}] must be an integer, got {x!r}")
            navg.append(x)
        band = d.get("band_hz")
        if not (isinstance(band, list) and len(band) == 2):
            raise InputError('"frf.band_hz" must be [low, high]')
        return cls(
            freq_hz=np.array(num["freq_hz"]),
            response=np.array(num["re"]) + 1j * np.array(num["im"]),
            coherence=np.array(coh),
            n_averages=np.array(navg, dtype=int),
            band_hz=tuple(band),
            sample_period_s=d.get("sample_period_s"),
        )


@dataclass(frozen=True)
class PlantFile:
    """An identified plant with its convention, uncertainties, fit verdict, provenance and the
    measured FRF behind it.

    Parameters
    ----------
    plant : PlantModel
        The fitted model, its delay in ``convention``.
    convention : {"sampled", "continuous"}
    sample_period_s : float or None
        The log's sample period, s (required for "sampled").
    std, fit, source : dict
        Standard errors, the fit's verdict, and how the log was read (module docstring).
    frf : MeasuredFRF or None
        The measured FRF the certificate is computed from; None when there is none (a plant
        written by hand, or a version 1 file).
    version : int
        The schema version the file was read from (:data:`VERSION` for a new one); it is always
        saved as :data:`VERSION`.
    """

    plant: PlantModel
    convention: str
    sample_period_s: float | None
    std: dict = field(default_factory=dict)
    fit: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)
    frf: MeasuredFRF | None = None
    version: int = VERSION

    def __post_init__(self) -> None:
        if not isinstance(self.plant, PlantModel):
            raise TypeError("plant must be a PlantModel")
        if self.convention not in CONVENTIONS:
            raise InputError(f"convention must be one of {CONVENTIONS}, got {self.convention!r}")
        if self.sample_period_s is not None:
            x = _files.json_number(self.sample_period_s, "sample_period_s")
            if not x > 0:
                raise InputError(f"sample_period_s must be > 0, got {x!r}")
            object.__setattr__(self, "sample_period_s", x)
        elif self.convention == "sampled":
            raise InputError("a plant in the 'sampled' convention needs sample_period_s (the period it was sampled at)")
        for name in ("std", "fit", "source"):
            if not isinstance(getattr(self, name), dict):
                raise InputError(f"{name} must be a dict, got {type(getattr(self, name)).__name__}")
        if self.frf is not None and not isinstance(self.frf, MeasuredFRF):
            raise TypeError("frf must be a MeasuredFRF or None")
        if type(self.version) is not int or self.version not in READS_VERSIONS:
            raise InputError(f"version must be one of {READS_VERSIONS}, got {self.version!r}")

    def to_dict(self) -> dict:
        """The whole plant.json object, in the current format version."""
        p = self.plant
        return {
            "format": FORMAT,
            "version": VERSION,
            "model": {"freq_hz": p.freq_hz, "zeta": p.zeta, "delay_s": p.delay_s, "gain": p.gain},
            "convention": self.convention,
            "sample_period_s": self.sample_period_s,
            "std": dict(self.std),
            "fit": dict(self.fit),
            "source": dict(self.source),
            "frf": None if self.frf is None else self.frf.to_dict(),
        }

    def save(self, path) -> None:
        """Write the file atomically (valid JSON: no NaN or Infinity literals)."""
        try:
            text = json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"
        except ValueError:
            raise InputError("plant file holds a non-finite number (std, fit or model); JSON cannot carry it") from None
        write_text_atomic(path, text)

    def sampled_plant(self, dt_s: float) -> PlantModel:
        """The model in the sampled convention at period ``dt_s`` (s): what the predictor uses."""
        dt_s = float(dt_s)
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise InputError(f"dt_s must be a finite number > 0, got {dt_s!r}")
        p = self.plant
        d = to_sampled_delay(p.delay_s, self.convention, dt_s, self.sample_period_s)
        return PlantModel(freq_hz=p.freq_hz, zeta=p.zeta, delay_s=d, gain=p.gain)


def load_plant(path) -> PlantFile:
    """Read a plant.json; any problem is one ValueError sentence naming the file and the field."""
    return _files.read_json_as(path, "plant file", _MAX_BYTES, "a plant.json is at most a few megabytes", _from_dict)


def _from_dict(d) -> PlantFile:
    if not isinstance(d, dict):
        raise InputError("the top level must be a JSON object")
    if d.get("format") != FORMAT:
        raise InputError(f'"format" must be "{FORMAT}", got {d.get("format")!r}')
    version = d.get("version")
    if type(version) is not int or version not in READS_VERSIONS:  # not true, not 1.0
        raise InputError(f'"version" {version!r} is not supported (this rdht reads versions {READS_VERSIONS})')
    unknown = sorted(set(d) - set(_TOP_KEYS if version >= 2 else _TOP_KEYS[:-1]))
    if unknown:
        raise InputError(
            f"unknown top-level keys {unknown} (version {version} has {', '.join(_TOP_KEYS[: 8 + (version >= 2)])})"
        )
    m = d.get("model")
    if not isinstance(m, dict):
        raise InputError('"model" must be an object with freq_hz, zeta, delay_s, gain')
    vals = {}
    for k in _MODEL_KEYS:
        if k not in m:
            raise InputError(f'"model.{k}" is missing')
        vals[k] = _files.json_number(m[k], f"model.{k}")
    plant = PlantModel(**vals)
    conv = d.get("convention")
    if conv not in CONVENTIONS:
        raise InputError(f'"convention" must be one of {CONVENTIONS}, got {conv!r}')
    sp = d.get("sample_period_s")
    if sp is not None:
        sp = _files.json_number(sp, "sample_period_s")
    std = d.get("std", {})
    if not isinstance(std, dict):
        raise InputError('"std" must be an object')
    for k, v in std.items():
        if v is None:  # a standard error the data did not determine
            continue
        x = _files.json_number(v, f"std.{k}")
        if x < 0:
            raise InputError(f"std.{k} must be >= 0, got {x!r}")
    fit = d.get("fit", {})
    if not isinstance(fit, dict):
        raise InputError('"fit" must be an object')
    q = fit.get("fit_quality")
    if q is not None and q not in ("good", "poor"):
        raise InputError(f'"fit.fit_quality" must be "good" or "poor", got {q!r}')
    source = d.get("source", {})
    if not isinstance(source, dict):
        raise InputError('"source" must be an object')
    for k in ("path", "input", "output", "sha256", "time_column"):
        if source.get(k) is not None and not isinstance(source[k], str):
            raise InputError(f'"source.{k}" must be a string, got {source[k]!r}')
    if source.get("fs_hz") is not None:
        _files.json_number(source["fs_hz"], "source.fs_hz")
    if "fill_gaps" in source and not isinstance(source["fill_gaps"], bool):
        raise InputError(f'"source.fill_gaps" must be true or false, got {source["fill_gaps"]!r}')
    frf = None
    if version >= 2 and d.get("frf") is not None:
        frf = MeasuredFRF.from_dict(d["frf"])
    return PlantFile(
        plant=plant,
        convention=conv,
        sample_period_s=sp,
        std=dict(std),
        fit=dict(fit),
        source=dict(source),
        frf=frf,
        version=version,
    )
