"""Reading experiment logs (CSV with a header, MATLAB .mat, NumPy .npz) and FRF files.

Every problem a user can make with a file gets one sentence naming the file, the column and
the row: missing file, missing column, non-numeric cell, NaN or inf, time not increasing or
not uniform, record too short for a band, input without excitation.

Limits (checked before anything is loaded): only regular files are read (not a device such
as /dev/zero, not a FIFO); a CSV file may be up to ``MAX_CSV_BYTES`` (256 MiB) on disk; the
arrays a .npz or .mat file declares may hold up to ``MAX_ARRAY_BYTES`` (512 MiB) in all, so
a small compressed file cannot expand to gigabytes in memory.
"""

from __future__ import annotations

import csv
import math
import os
import struct
import zipfile
import zlib
from dataclasses import dataclass, field

import numpy as np

from rdht import _files
from rdht._validate import InputError
from rdht.ident.frf import FrequencyResponse
from rdht.model.plantfile import FRF_MAGNITUDE_RANGE

MAX_CSV_BYTES = 256 * 2**20
MAX_ARRAY_BYTES = 512 * 2**20
MIN_BAND_POWER = 0.01  # fraction of the input's power (without its mean) that must lie in the fit band


class LogError(InputError):
    """A problem with a log file, in one sentence."""


@dataclass(frozen=True)
class Log:
    """Named columns sampled at ``fs_hz``; ``t_s`` is the time axis (s)."""

    path: str
    columns: dict
    t_s: np.ndarray
    fs_hz: float
    filled: dict = field(default_factory=dict)  # column -> samples filled in (read_log(fill_gaps=True))

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise LogError(f"{self.path}: no column {name!r}; columns are {', '.join(sorted(self.columns))}")
        return self.columns[name]

    @property
    def duration_s(self) -> float:
        """The record's length, s (samples over the sample rate)."""
        return self.t_s.size / self.fs_hz


def _csv_rows(fh):
    """Data rows of a CSV, skipping blank lines and lines starting with '#'."""
    for line in fh:
        if line.lstrip().startswith("#") or not line.strip():
            continue
        yield line


def _read_csv(path: str) -> dict[str, np.ndarray]:
    max_bytes = MAX_CSV_BYTES
    size = os.path.getsize(path)
    if size > max_bytes:
        raise LogError(
            f"{path}: the file holds {size / 2**20:.0f} MiB, more than the {max_bytes / 2**20:.0f} MiB "
            f"a CSV log may hold; split it or save it as .npz"
        )
    # utf-8-sig: a byte-order mark (Excel's UTF-8 export) is not part of the first column's name
    with open(path, newline="", encoding="utf-8-sig") as fh:
        try:
            lines = list(_csv_rows(fh))
        except UnicodeDecodeError as exc:
            raise LogError(
                f"{path}: not a UTF-8 text file (byte {exc.start} of a line cannot be decoded); "
                f"a CSV log must be UTF-8 or ASCII text"
            ) from None
        reader = csv.reader(lines)
        lineno = 1
        try:
            try:
                header = next(reader)
            except StopIteration:
                raise LogError(f"{path}: the file is empty; expected a header row and data rows") from None
            header = [h.strip() for h in header]
            if not header or any(h == "" for h in header):
                raise LogError(f"{path}: the header row has an empty column name")
            dup = sorted({h for h in header if header.count(h) > 1})
            if dup:
                raise LogError(
                    f"{path}: the header names column {dup[0]!r} more than once; column names must be unique"
                )
            try:
                float(header[0])
                raise LogError(f"{path}: the first row is numeric; the file needs a header row of column names")
            except ValueError:
                pass
            fast = _fast_rows(lines[1:], len(header))
            if fast is not None:
                return {name: fast[:, i] for i, name in enumerate(header)}
            rows = []
            for lineno, row in enumerate(reader, start=2):
                if not row or all(c.strip() == "" for c in row):
                    continue
                if len(row) != len(header):
                    raise LogError(f"{path}: row {lineno} has {len(row)} cells, the header has {len(header)}")
                vals = []
                for name, cell in zip(header, row, strict=False):
                    try:
                        vals.append(float(cell))
                    except ValueError:
                        raise LogError(
                            f"{path}: row {lineno}, column {name!r}: {cell.strip()[:40]!r} is not a number"
                        ) from None
                rows.append(vals)
        except csv.Error as exc:  # e.g. a field longer than csv.field_size_limit()
            raise LogError(f"{path}: row {lineno + 1} is not valid CSV ({exc})") from None
        except UnicodeDecodeError as exc:
            raise LogError(
                f"{path}: not a UTF-8 text file (byte {exc.start} of a line cannot be decoded); "
                f"a CSV log must be UTF-8 or ASCII text"
            ) from None
    if not rows:
        raise LogError(f"{path}: no data rows after the header")
    data = np.array(rows, dtype=float)
    return {name: data[:, i] for i, name in enumerate(header)}


def _fast_rows(lines: list[str], ncols: int) -> np.ndarray | None:
    """All data rows at C speed when the file is a plain table of numbers; None (the careful
    reader then finds the row, column and cell at fault) otherwise."""
    if not lines or any('"' in ln for ln in lines[:1]):
        return None
    try:
        data = np.loadtxt(lines, delimiter=",", dtype=float, ndmin=2, comments=None)
    except (ValueError, IndexError):
        return None
    return data if data.shape[1] == ncols else None


def _check_declared(path: str, arrays, max_bytes: int) -> None:
    """Refuse a file whose declared arrays (name, shape, bytes per item) exceed ``max_bytes``."""
    total = 0
    for name, shape, itemsize in arrays:
        n = 1
        for d in shape:
            n *= int(d)
        total += n * itemsize
        if total > max_bytes:
            raise LogError(
                f"{path}: array {name!r} of shape {tuple(int(d) for d in shape)} brings the declared "
                f"data to {total / 2**20:.0f} MiB, more than the {max_bytes / 2**20:.0f} MiB a log may "
                f"hold; nothing was loaded"
            )


# MATLAB class -> bytes per element in memory (mxCHAR is 2, complex is not counted twice)
_MX_ITEMSIZE = {4: 2, 6: 8, 7: 4, 8: 1, 9: 1, 10: 2, 11: 2, 12: 4, 13: 4, 14: 8, 15: 8}


def _mat_matrix_bytes(head: bytes, e: str) -> int:
    """Declared in-memory bytes of a miMATRIX element from its first bytes (tag, array flags,
    dimensions); 0 when they cannot be read (the streamed size then rules)."""
    try:
        mdtype, _ = struct.unpack(e + "II", head[:8])
        if mdtype != 14:  # miMATRIX
            return 0
        flags = struct.unpack(e + "I", head[16:20])[0]
        cls = flags & 0xFF
        dtype, nb = struct.unpack(e + "II", head[24:32])
        if dtype != 5 or nb % 4:  # dimensions: miINT32
            return 0
        dims = struct.unpack(e + f"{nb // 4}i", head[32 : 32 + nb])
    except struct.error:
        return 0
    n = 1
    for d in dims:
        n *= max(int(d), 0)
    return n * _MX_ITEMSIZE.get(cls, 8)


def _mat_declared_bytes(path: str, limit: int) -> int:
    """Bytes a MATLAB v5 file's variables take once loaded, read from the element headers and,
    for compressed elements, by decompressing in bounded chunks that are counted and dropped:
    a compressed bomb is refused after ``limit`` bytes, never held in memory."""
    total = 0
    with open(path, "rb") as fh:
        head = fh.read(128)
        e = {b"IM": "<", b"MI": ">"}.get(head[126:128])
        if len(head) < 128 or e is None:  # not v5 (v4 is never compressed; loadmat judges it)
            return os.path.getsize(path)
        while total <= limit:
            tag = fh.read(8)
            if len(tag) < 8:
                break
            mdtype, nbytes = struct.unpack(e + "II", tag)
            if mdtype >> 16:  # small data element: its data is inside the tag
                continue
            if mdtype != 15:  # miCOMPRESSED; anything else is stored as is, padded to 8 bytes
                start = fh.tell()
                total += max(nbytes, _mat_matrix_bytes(tag + fh.read(min(nbytes, 64)), e))
                fh.seek(start + nbytes + (-nbytes % 8))
                continue
            d = zlib.decompressobj()
            left, streamed, declared, first = nbytes, 0, 0, b""
            while left > 0 and total + max(streamed, declared) <= limit:
                chunk = fh.read(min(1 << 16, left))
                if not chunk:
                    break
                left -= len(chunk)
                data = chunk
                while data:
                    out = d.decompress(data, 1 << 20)
                    if len(first) < 64:
                        first += out[: 64 - len(first)]
                        declared = _mat_matrix_bytes(first, e) if len(first) >= 40 else 0
                    streamed += len(out)
                    if total + max(streamed, declared) > limit:
                        break
                    data = d.unconsumed_tail
            fh.seek(left, 1)
            total += max(streamed, declared)
    return total


def _read_mat(path: str) -> dict[str, np.ndarray]:
    from scipy.io import loadmat

    try:
        declared = _mat_declared_bytes(path, MAX_ARRAY_BYTES)
    except (OSError, zlib.error) as exc:
        raise LogError(f"{path}: not a readable MATLAB .mat file ({exc})") from None
    if declared > MAX_ARRAY_BYTES:
        raise LogError(
            f"{path}: the variables of this .mat file hold more than {MAX_ARRAY_BYTES / 2**20:.0f} MiB "
            f"once loaded, the limit for a log; nothing was loaded"
        )
    try:
        raw = loadmat(path, squeeze_me=True)
    except Exception as exc:  # scipy raises several types for a bad file
        raise LogError(f"{path}: not a readable MATLAB .mat file ({exc})") from None
    return {k: v for k, v in raw.items() if not k.startswith("__")}


def _npz_declared(path: str) -> list:
    out = []
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            with zf.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                else:
                    shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
            out.append((name, shape, max(dtype.itemsize, 1)))
            out.append((name + " (stored)", (info.file_size,), 1))
    return out


def _read_npz(path: str) -> dict[str, np.ndarray]:
    max_bytes = MAX_ARRAY_BYTES
    try:
        declared = _npz_declared(path)
    except Exception as exc:
        raise LogError(f"{path}: not a readable .npz file ({exc})") from None
    # each array counted once by its header and once by its declared stored size: the larger rules
    _check_declared(path, [d for d in declared if not d[0].endswith(" (stored)")], max_bytes)
    _check_declared(path, [d for d in declared if d[0].endswith(" (stored)")], max_bytes)
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as exc:
        raise LogError(f"{path}: not a readable .npz file ({exc})") from None


def read_columns(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """All columns of a log file, by extension (.csv/.txt, .mat, .npz)."""
    path = os.fspath(path)
    try:
        _files.check_regular_file(path, "log file")
    except InputError as exc:
        raise LogError(str(exc)) from None
    ext = os.path.splitext(path)[1].lower()
    if ext in (".csv", ".txt", ""):
        cols = _read_csv(path)
    elif ext == ".mat":
        cols = _read_mat(path)
    elif ext == ".npz":
        cols = _read_npz(path)
    else:
        raise LogError(f"{path}: unknown log format {ext!r}; use .csv, .mat or .npz")
    out = {}
    for k, v in cols.items():
        a = np.asarray(v)
        if a.dtype.kind in "biuf" and a.ndim == 1:
            out[k] = a.astype(float)
        elif a.dtype.kind in "biuf" and a.ndim == 2 and 1 in a.shape:
            out[k] = a.ravel().astype(float)
    return out


def _check_finite(path: str, name: str, x: np.ndarray) -> None:
    bad = np.nonzero(~np.isfinite(x))[0]
    if bad.size:
        raise LogError(
            f"{path}: column {name!r} has a non-finite value ({float(x[bad[0]])!r}) at data row {bad[0] + 1}"
        )


MAX_GAP_SAMPLES = 10  # longest run of lost samples read_log(fill_gaps=True) interpolates
MAX_GAP_FRACTION = 0.1  # largest share of filled rows: beyond it the FRF would be the filler's


def _fill_gaps(path: str, name: str, x: np.ndarray) -> tuple[np.ndarray, int]:
    bad = ~np.isfinite(x)
    if not bad.any():
        return x, 0
    k = np.nonzero(bad)[0]
    if bad[0] or bad[-1]:
        raise LogError(
            f"{path}: column {name!r} has non-finite samples at the start or end of the log; "
            "trim them (gaps are filled only between finite samples)"
        )
    # runs of consecutive bad samples
    starts = k[np.r_[True, np.diff(k) > 1]]
    ends = k[np.r_[np.diff(k) > 1, True]]
    longest = int((ends - starts).max()) + 1
    if longest > MAX_GAP_SAMPLES or k.size > MAX_GAP_FRACTION * x.size:
        raise LogError(
            f"{path}: column {name!r} has {k.size} non-finite samples (longest run {longest}); "
            f"gaps are filled only up to {MAX_GAP_SAMPLES} samples in a row and "
            f"{MAX_GAP_FRACTION:.0%} of the rows"
        )
    good = np.nonzero(~bad)[0]
    out = x.copy()
    out[k] = np.interp(k, good, x[good])
    return out, int(k.size)


def read_log(
    path: str | os.PathLike,
    columns: list[str],
    time_column: str | None = "t",
    fs_hz: float | None = None,
    uniform_tolerance: float = 1e-3,
    fill_gaps: bool = False,
) -> Log:
    """Read the named columns of a log, with a checked uniform time axis.

    Parameters
    ----------
    path : str
        .csv (header row), .mat or .npz.
    columns : list of str
        Columns to read (each must exist, be numeric and finite).
    time_column : str or None
        Column holding time in s; ignored when ``fs_hz`` is given.
    fs_hz : float, optional
        Sample rate, Hz, when the log has no time column.
    uniform_tolerance : float
        Allowed relative deviation of a time step from the median step.
    fill_gaps : bool
        Fill short runs of non-finite samples in the data columns (lost samples of an
        ``rdht run`` log: at most ``MAX_GAP_SAMPLES`` in a row, at most ``MAX_GAP_FRACTION`` of
        the rows, with finite samples on both sides) by linear interpolation over the sample
        index; ``Log.filled`` counts them. Without it a non-finite sample is an error.
    """
    path = os.fspath(path)
    cols = read_columns(path)
    avail = ", ".join(sorted(cols)) or "(none)"
    filled = {}
    for name in columns:
        if name not in cols:
            raise LogError(f"{path}: no column {name!r}; columns are {avail}")
        if fill_gaps:
            cols[name], n_filled = _fill_gaps(path, name, cols[name])
            if n_filled:
                filled[name] = n_filled
        _check_finite(path, name, cols[name])
    n = cols[columns[0]].size if columns else 0
    for name in columns:
        if cols[name].size != n:
            raise LogError(f"{path}: column {name!r} has {cols[name].size} samples, {columns[0]!r} has {n}")
    if fs_hz is not None:
        if not (fs_hz > 0 and math.isfinite(fs_hz)):
            raise LogError(f"fs_hz must be a positive number of Hz, got {fs_hz!r}")
        _check_rate_against_time(path, cols.get(time_column) if time_column else None, time_column, fs_hz, n)
        t = np.arange(n) / fs_hz
    else:
        if time_column is None or time_column not in cols:
            raise LogError(
                f"{path}: no time column {time_column!r}; columns are {avail} "
                f"(name the time column or give the sample rate)"
            )
        t = cols[time_column]
        _check_finite(path, time_column, t)
        if t.size != n:
            raise LogError(f"{path}: time column {time_column!r} has {t.size} samples, data has {n}")
        if n < 2:
            raise LogError(f"{path}: only {n} sample(s); a log needs many")
        dtv = np.diff(t)
        bad = np.nonzero(dtv <= 0)[0]
        if bad.size:
            raise LogError(
                f"{path}: time column {time_column!r} does not increase at data row {bad[0] + 2} "
                f"({float(t[bad[0]])!r} then {float(t[bad[0] + 1])!r})"
            )
        med = float(np.median(dtv))
        off = np.nonzero(np.abs(dtv - med) > uniform_tolerance * med)[0]
        if off.size:
            raise LogError(
                f"{path}: time column {time_column!r} is not uniformly sampled: step "
                f"{float(dtv[off[0]])!r} s at data row {off[0] + 2}, median step {med!r} s"
            )
        fs_hz = _rate_from_time(t)
    return Log(path=path, columns={k: cols[k] for k in columns}, t_s=t, fs_hz=float(fs_hz), filled=filled)


def _check_rate_against_time(path: str, t, time_column: str, fs_hz: float, n: int) -> None:
    """A rate given for a log that also has a usable time column must agree with it (to 0.1 %):
    a wrong rate scales every fitted frequency by the error without any other sign."""
    if t is None or t.size != n or n < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        return
    rate = _rate_from_time(t)
    if abs(rate - fs_hz) > 1e-3 * rate:
        raise LogError(
            f"{path}: the sample rate given, {fs_hz:g} Hz, contradicts the time column {time_column!r}, "
            f"which gives {rate:.6g} Hz; give the rate only for a log without a time column"
        )


def _rate_from_time(t: np.ndarray) -> float:
    """Sample rate from a uniform time column, Hz: the mean step over the whole record, and the
    nearest 9-significant-digit number when within 1e-9 of it (t = k / 1000 written in decimal
    gives 1000.0000000001, which is 1000)."""
    fs = (t.size - 1) / float(t[-1] - t[0])
    nice = float(f"{fs:.9g}")
    return nice if abs(nice - fs) <= 1e-9 * fs else fs


def check_excitation(log: Log, input_column: str, band_hz: tuple[float, float]) -> None:
    """Refuse records that cannot give an FRF over ``band_hz``."""
    u = log[input_column]
    lo, hi = band_hz
    for name, x in log.columns.items():
        peak = float(np.max(np.abs(x)))
        limit = 1e150 / x.size  # |FFT|^2 of the record reaches (peak n)^2: keep it below 1e300
        if not (peak <= limit):
            raise LogError(
                f"{log.path}: column {name!r} holds values up to {peak:.3g}, too large for its spectra "
                f"to stay finite (at most {limit:.3g} for {x.size} samples); rescale the column"
            )
    if hi >= log.fs_hz / 2:
        raise LogError(
            f"{log.path}: band upper end {hi:g} Hz is not below the Nyquist frequency {log.fs_hz / 2:g} Hz of the log"
        )
    need = 4.0 / max(lo, 1e-9) if lo > 0 else 8.0 / hi
    if log.duration_s < need:
        raise LogError(
            f"{log.path}: the record lasts {log.duration_s:.3g} s, too short for a band starting at "
            f"{lo:g} Hz (needs at least {need:.3g} s)"
        )
    if not (np.std(u) > 1e-9 * max(1.0, float(np.max(np.abs(u))))):
        raise LogError(
            f"{log.path}: input column {input_column!r} is constant: there is no excitation to identify from"
        )
    # where the input's power lies: a band with (almost) none of it cannot be identified
    x = u - u.mean()
    p = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(x.size, 1.0 / log.fs_hz)
    m = (f >= lo) & (f <= hi)
    frac = float(p[m].sum() / p.sum())
    if frac < MIN_BAND_POWER:
        raise LogError(
            f"{log.path}: input column {input_column!r} has {frac:.2%} of its power in the band "
            f"{lo:g}-{hi:g} Hz (its excitation is around {f[int(np.argmax(p))]:.4g} Hz); the band needs "
            f"at least {MIN_BAND_POWER:.0%}: excite the band or fit another one"
        )


def read_frf(path: str | os.PathLike) -> FrequencyResponse:
    """An FRF file: columns ``freq_hz``, ``re``, ``im`` (and optionally ``coherence``)."""
    path = os.fspath(path)
    cols = read_columns(path)
    for name in ("freq_hz", "re", "im"):
        if name not in cols:
            raise LogError(f"{path}: an FRF file needs columns freq_hz, re, im; {name!r} is missing")
        _check_finite(path, name, cols[name])
    f = cols["freq_hz"]
    d = np.diff(f)
    bad = np.nonzero(d <= 0)[0]
    if bad.size:
        raise LogError(f"{path}: freq_hz does not increase at data row {bad[0] + 2}")
    lo, hi = FRF_MAGNITUDE_RANGE
    mag = np.hypot(cols["re"], cols["im"])
    bad = np.nonzero(~((mag >= lo) & (mag <= hi)))[0]
    if bad.size:
        k = int(bad[0])
        raise LogError(
            f"{path}: |H| = {float(mag[k]):.3g} at data row {k + 1} ({float(f[k]):g} Hz) is outside "
            f"[{lo:g}, {hi:g}]: not a measured response (re and im both 0, or beyond what a fit can use)"
        )
    coh = cols.get("coherence", np.full(f.size, np.nan))
    return FrequencyResponse(
        freq_hz=f,
        response=cols["re"] + 1j * cols["im"],
        coherence=coh,
        n_averages=1,
        sample_period_s=None,
        meta={"path": path},
    )


def is_frf_file(path: str | os.PathLike) -> bool:
    """True when a CSV's header names freq_hz, re and im."""
    path = os.fspath(path)
    if not os.path.isfile(path) or os.path.splitext(path)[1].lower() not in (".csv", ".txt", ""):
        return False
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            header = next(csv.reader(_csv_rows(fh)), [])
    except (csv.Error, UnicodeDecodeError):
        return False  # read_log says what is wrong with it
    names = {h.strip() for h in header}
    return {"freq_hz", "re", "im"} <= names
