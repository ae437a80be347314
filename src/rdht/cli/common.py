"""Helpers shared by the subcommands: the one-line user error, the parser, flag converters."""

from __future__ import annotations

import argparse
import math
import os


class UserError(Exception):
    """A problem with what the user gave: reported in one line, exit code 2."""


class Parser(argparse.ArgumentParser):
    """The parser of ``rdht`` and its subcommands: a bad flag is a :class:`UserError` (one line,
    exit code 2), not argparse's usage dump."""

    def error(self, message: str):  # one line, no usage dump
        """Raise the message as a :class:`UserError` naming the command's ``--help``."""
        raise UserError(f"{message} (see '{self.prog} --help')")


def _flag_type(parse, unparsed: str, refused: str, accept):
    """argparse type: ``parse(text)`` that ``accept`` takes; the message is ``unparsed`` when
    the text does not parse, ``refused`` when the value is not accepted, each with the text."""

    def conv(text: str):
        try:
            x = parse(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{unparsed}, got {text!r}") from None
        if not accept(x):
            raise argparse.ArgumentTypeError(f"{refused}, got {text!r}")
        return x

    return conv


def finite(name: str):
    """argparse type: a finite float, named ``name`` in the message."""
    return _flag_type(float, f"{name} must be a number", f"{name} must be finite", math.isfinite)


def non_negative_int(name: str):
    """argparse type: an integer >= 0 (a seed, a count), named ``name`` in the message."""
    rule = f"{name} must be an integer >= 0"
    return _flag_type(int, rule, rule, lambda x: x >= 0)


def add_number(parser, flag: str, **kwargs) -> None:
    """Register ``flag`` taking one finite number (:func:`finite`); ``kwargs`` as argparse's."""
    parser.add_argument(flag, type=finite(flag), **kwargs)


def add_band(parser, flag: str, **kwargs) -> None:
    """Register ``flag`` taking two finite numbers LOW HIGH (a frequency band, Hz)."""
    parser.add_argument(flag, nargs=2, type=finite(flag), metavar=("LOW", "HIGH"), **kwargs)


def add_fit_band(parser) -> None:
    """Register ``--band LOW HIGH``: the band of the second-order-plus-delay fit, Hz (default
    1 80, the library's); :func:`fit_band` reads it back checked."""
    add_band(parser, "--band", default=[1.0, 80.0], help="fit band in Hz (default 1 80)")


def fit_band(args) -> tuple[float, float]:
    """The ``--band`` of :func:`add_fit_band`, checked (:func:`check_band`)."""
    return check_band(args.band, "--band")


def add_columns(parser) -> None:
    """Register ``--input`` and ``--output``: the log's input and output columns (T_d, T_p)."""
    parser.add_argument("--input", default="T_d", help="input column (default T_d)")
    parser.add_argument("--output", default="T_p", help="output column (default T_p)")


def add_json_flag(parser) -> None:
    """Register ``--json``: the report as one JSON object."""
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def check_positive(value: float, flag: str, unit: str = "") -> None:
    """A flag that must be > 0 (NaN refused): UserError naming it, its value and its unit."""
    if not value > 0:
        raise UserError(f"{flag} must be > 0{' ' + unit if unit else ''}, got {value:g}")


def check_band(band, flag: str, open_low: bool = False) -> tuple[float, float]:
    """A band LOW HIGH, Hz, with 0 <= LOW < HIGH (0 < LOW when ``open_low``), as a tuple."""
    lo, hi = band
    if not ((lo > 0 if open_low else lo >= 0) and lo < hi):
        rule = "0 < LOW < HIGH" if open_low else "0 <= LOW < HIGH"
        raise UserError(f"{flag} must be two frequencies LOW HIGH with {rule}, got {lo:g} {hi:g}")
    return (lo, hi)


def check_rt_priority(priority: int) -> None:
    """``--rt-priority`` in 0-99 (0: no real-time request)."""
    if not 0 <= priority <= 99:
        raise UserError(f"--rt-priority must lie in 0-99 (0: no real-time request), got {priority}")


def check_out_path(path: str, exts: tuple[str, ...], flag: str) -> str:
    """An output file the user named: its folder exists, its extension is one of ``exts``, and
    it is not a folder or a device (it is written atomically: a temporary file, then a rename)."""
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise UserError(f"{flag} {path}: directory {d} does not exist")
    if not path.lower().endswith(exts):
        raise UserError(f"{flag} {path}: the file name must end in {' or '.join(exts)}")
    if os.path.isdir(path):
        raise UserError(f"{flag} {path}: is a directory")
    if os.path.exists(path) and not os.path.isfile(path):
        raise UserError(f"{flag} {path}: exists and is not a regular file")
    return path


def check_chirp_size(args) -> None:
    """Bound a chirp's flags up front (sample count, peak value), naming the flags."""
    from rdht.ident.excitation import MAX_SAMPLES

    fs = getattr(args, "fs", None) or 1000.0
    if not (args.duration > 0):
        raise UserError(f"--duration must be > 0 s, got {args.duration:g}")
    n = args.duration * fs
    if n > MAX_SAMPLES:
        raise UserError(
            f"--duration {args.duration:g} s at {fs:g} Hz gives {n:.3g} samples, more than the "
            f"limit of {MAX_SAMPLES:,} ({MAX_SAMPLES / fs:.4g} s at this rate)"
        )
    if not (abs(args.bias) + abs(args.amplitude) <= 1e150):
        raise UserError(f"--bias + --amplitude must stay at most 1e150 Nm, got {args.bias:g} and {args.amplitude:g}")


HOSE_CM_RANGE = (10.0, 2000.0)  # the twin's calibrated family spans 100-200 cm; far beyond, its line model
# takes minutes per second of simulation (1e7 cm hung rdht run --io twin and serve-twin)


def check_hose_cm(hose_cm: float, flag: str) -> float:
    """A hose length, cm, within :data:`HOSE_CM_RANGE` (UserError naming ``flag`` otherwise)."""
    lo, hi = HOSE_CM_RANGE
    if not (lo <= hose_cm <= hi):
        raise UserError(f"{flag} must lie between {lo:g} and {hi:g} cm, got {hose_cm:g}")
    return hose_cm


def same_file(a, b) -> bool:
    """True when paths ``a`` and ``b`` name one file (the same path, or one file through links)."""
    if not a or not b:
        return False
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)


def add_twin_argument(parser) -> None:
    """Register ``--twin TWIN_JSON`` on a command that uses the twin."""
    parser.add_argument(
        "--twin",
        metavar="TWIN_JSON",
        default=None,
        help="the twin's physical parameters from this twin file (rdht twin calibrate writes one; "
        "default: the paper's bench)",
    )


def add_twin_with_hose(parser) -> None:
    """Register ``--hose-cm`` (optional: the twin's own hose by default) and ``--twin TWIN_JSON``
    on a command that plays the twin (see :func:`twin_params`)."""
    add_number(parser, "--hose-cm", default=None, help="hose length, cm, 10-2000 (default: the twin's, 150)")
    add_twin_argument(parser)


def twin_params(args, hose_cm: float | None = None, hose_flag: str = "--hose-cm"):
    """The twin's parameters for a command: ``--twin``'s file, or the paper's bench; a hose
    length the user gave (cm) replaces the file's, otherwise the file's stays (150 cm for the
    paper's bench)."""
    from rdht._validate import InputError
    from rdht.twin import twinfile
    from rdht.twin.params import paper_bench

    path = getattr(args, "twin", None)
    if path is None:
        params = paper_bench()
    else:
        try:
            params = twinfile.load(path)
        except InputError as exc:
            raise UserError(f"--twin: {exc}") from None
    if hose_cm is not None:
        params = params.with_hose(check_hose_cm(hose_cm, hose_flag) / 100.0)
    return params
