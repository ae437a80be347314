"""The run log: ``t, seq, setpoint, T_p, T_o, command, fault, latency_us``.

Rows go into a preallocated chunk; a full chunk is spilled as raw doubles to an anonymous
temporary file (one write, no formatting in the loop). ``close`` writes the CSV atomically
(temporary file in the same directory, then ``os.replace``) with its units in the sidecar
``<log>.units.json``, as every CSV of the tool: the log of an interrupted run is
complete up to its last sample, and there is never a half-written file.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from array import array

import numpy as np

from rdht import _files

COLUMNS = ("t", "seq", "setpoint", "T_p", "T_o", "command", "fault", "latency_us")
UNITS = {
    "t": "s",
    "seq": "1",
    "setpoint": "Nm",
    "T_p": "Nm",
    "T_o": "Nm",
    "command": "Nm",
    "fault": "1",
    "latency_us": "us",
}
_NCOL = len(COLUMNS)
_FORMATS = ("%.6f", "%d", "%.9g", "%.9g", "%.9g", "%.9g", "%d", "%.2f")


class RunLog:
    """Row buffer of a run; ``path`` None keeps nothing on disk."""

    def __init__(self, path: str | os.PathLike | None, chunk_rows: int = 1000) -> None:
        self.path = None if path is None else os.fspath(path)
        self._chunk = chunk_rows
        self._buf = array("d", bytes(8 * _NCOL * chunk_rows))
        self._i = 0  # next free slot (in doubles)
        self._end = len(self._buf)
        self.rows = 0
        spill_dir = os.path.dirname(os.path.abspath(self.path)) if self.path else None
        try:
            self._spill = tempfile.TemporaryFile(dir=spill_dir)  # noqa: SIM115 - closed by close()
        except OSError as exc:  # name the log the user asked for, not the spill file
            raise type(exc)(exc.errno, exc.strerror, self.path) from None

    def row(self, t, seq, setpoint, tp, to, command, fault, latency_us) -> None:
        """Append one sample's row (the columns of the log, in order)."""
        b, i = self._buf, self._i
        b[i] = t
        b[i + 1] = seq
        b[i + 2] = setpoint
        b[i + 3] = tp
        b[i + 4] = to
        b[i + 5] = command
        b[i + 6] = fault
        b[i + 7] = latency_us
        i += _NCOL
        self.rows += 1
        if i >= self._end:
            self._spill.write(b)
            i = 0
        self._i = i

    def _chunks(self):
        """The rows so far, chunk by chunk (bounded memory however long the run)."""
        self._spill.flush()
        self._spill.seek(0)
        while True:
            block = np.fromfile(self._spill, dtype=float, count=_NCOL * self._chunk)
            if block.size == 0:
                break
            yield block.reshape(-1, _NCOL)
        self._spill.seek(0, os.SEEK_END)
        if self._i:
            yield np.frombuffer(self._buf, dtype=float, count=self._i).reshape(-1, _NCOL)

    def data(self) -> np.ndarray:
        """All rows so far, (rows, 8) (for tests and short runs)."""
        parts = list(self._chunks())
        return np.concatenate(parts) if parts else np.zeros((0, _NCOL))

    def close(self) -> int:
        """Write the CSV atomically, chunk by chunk; returns the number of rows."""
        if self.path is not None:
            from rdht.ident.excitation import units_path

            sidecar = units_path(self.path)
            wrote_sidecar = False
            try:
                with _files.atomic_write(self.path, "w", newline="") as fh:
                    fh.write(",".join(COLUMNS) + "\n")
                    for block in self._chunks():
                        np.savetxt(fh, block, fmt=_FORMATS, delimiter=",")
                    # the units sidecar every CSV of the tool has, once the rows are written and
                    # before the CSV takes its name: when the CSV is there, so are its units
                    meta = {"format": "rdht-units", "version": 1, "file": os.path.basename(self.path), "units": UNITS}
                    _files.write_text(sidecar, json.dumps(meta, indent=2) + "\n")
                    wrote_sidecar = True
            except BaseException:
                if wrote_sidecar:  # the CSV did not take its name: no sidecar without it
                    with contextlib.suppress(OSError):
                        os.remove(sidecar)
                raise
        self._spill.close()
        return self.rows
