"""``rdht export``: the designed controller (ctl.json) as C99 or IEC 61131-3 Structured Text,
generated from the same description as the Python kernel, or that C as an FMI co-simulation FMU."""

from __future__ import annotations

import contextlib
import os

from rdht.cli.common import UserError

_TARGETS = {
    "c": "C99: rdht_ctl.h + rdht_ctl.c (API rdht_ctl_init/reset/step/fault/prime)",
    "st": "IEC 61131-3 Structured Text: FB_RdhtTorqueController.st + .TcPOU, ST_RdhtCoefficients.TcDUT (TwinCAT 3)",
    "fmu": "FMI co-simulation FMU <CTL_JSON name>.fmu (FMI 3.0, or 2.0 with --fmi 2), compiled here",
}


def _out_dir(path: str) -> tuple[str, bool]:
    """The output directory, created if its parent exists; (path, created)."""
    if not path.strip():
        raise UserError("--out is empty; name the directory to write into (for the current one: --out .)")
    path = os.path.abspath(path)
    if os.path.isdir(path):
        if not os.access(path, os.W_OK | os.X_OK):
            raise UserError(f"--out {path}: the directory is not writable")
        return path, False
    if os.path.exists(path):
        raise UserError(f"--out {path}: exists and is not a directory")
    parent = os.path.dirname(path)
    if os.path.exists(parent) and not os.path.isdir(parent):
        raise UserError(f"--out {path}: {parent} is a file, not a directory")
    if not os.path.isdir(parent):
        raise UserError(f"--out {path}: the parent directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"--out {path}: the parent directory {parent} is not writable")
    try:
        os.mkdir(path)
    except OSError as exc:
        raise UserError(f"--out {path}: cannot create it ({exc.strerror})") from None
    return path, True


def _not_written(out: str, exc: OSError) -> UserError:
    """The one sentence for a file of the export that could not be written into ``out``."""
    what = f"{exc.filename}: " if exc.filename else ""
    return UserError(f"--out {out}: cannot write {what}{exc.strerror or exc}; nothing was written")


def _cmd_export(args) -> int:
    from rdht import workflow
    from rdht.control.controller import TorqueController
    from rdht.export.files import write_all

    if args.target == "st" and args.precision != "double":
        raise UserError("--precision applies to --target c only (the Structured Text block is LREAL)")
    if args.target == "fmu" and args.precision != "double":
        raise UserError(
            "--precision float cannot be an FMU: its values are FMI Float64 (FMI 2: Real, a double) and it runs "
            "the double build, bit-identical to the kernel; drop --precision"
        )
    if args.fmi is not None and args.target != "fmu":
        raise UserError(f"--fmi applies to --target fmu only, not --target {args.target}")
    # ValueError (one sentence) on a bad file; the generators need the coefficients, not numba
    ctl = TorqueController.load(args.ctl, design_only=True)
    name = os.path.splitext(os.path.basename(args.ctl))[0]
    if args.target == "fmu" and args.out.strip() and os.path.isdir(args.out):
        from rdht.export import fmu
        from rdht.export.files import check_target

        # the compile takes a while: a name in --out the archive may not take is refused first
        out = os.path.abspath(args.out)
        try:
            check_target(os.path.join(out, fmu.file_name(name)))
        except OSError as exc:
            raise _not_written(out, exc) from None
    # generated (an FMU compiled) before --out is touched: a failure leaves nothing
    files = workflow.export_files(ctl, args.target, precision=args.precision, fmi=args.fmi or "3", name=name)
    out, created = _out_dir(args.out)
    try:
        paths = write_all(out, files)
    except BaseException as exc:  # all or nothing: a folder created for the output goes too
        if created:
            with contextlib.suppress(OSError):
                os.rmdir(out)
        if not isinstance(exc, OSError):
            raise
        raise _not_written(out, exc) from None
    for p in paths:
        print(p)
    return 0


#: the targets, as --help lists them
_TARGETS_TEXT = "; ".join(f"{k}: {v}" for k, v in _TARGETS.items())
#: ``rdht export`` in ``rdht --help``
HELP = "the designed controller as C99, Structured Text or an FMU"
#: what ``rdht export --help`` says first
DESCRIPTION = (
    "Generate code for the controller in CTL_JSON (from 'rdht tune --save') "
    f"from the same equations as the Python kernel. Targets: {_TARGETS_TEXT}."
)


def add_arguments(p) -> None:
    """Register the flags of ``rdht export`` on its parser ``p``."""
    p.add_argument("ctl", metavar="CTL_JSON", help="controller file written by 'rdht tune --save'")
    p.add_argument("--target", required=True, choices=tuple(_TARGETS), help=f"what to generate ({_TARGETS_TEXT})")
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output directory (created if its parent exists); files are written atomically",
    )
    p.add_argument(
        "--precision",
        choices=("double", "float"),
        default="double",
        help="C only: arithmetic in double (default, bit-identical to the kernel) or float",
    )
    p.add_argument(
        "--fmi",
        choices=("3", "2"),
        default=None,
        help="FMU only: FMI version of the co-simulation FMU, 3 (default: 3.0) or 2 (2.0)",
    )
    p.set_defaults(func=_cmd_export)
