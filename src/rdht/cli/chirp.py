"""``rdht chirp``: write a linear chirp excitation as CSV."""

from __future__ import annotations

from rdht.cli.common import add_number, check_chirp_size, check_out_path

#: ``rdht chirp`` in ``rdht --help``
HELP = "write a linear chirp excitation as CSV"


def _cmd_chirp(args) -> int:
    from rdht.ident.excitation import chirp

    check_out_path(args.out, (".csv",), "--out")
    check_chirp_size(args)
    ex = chirp(args.f0, args.f1, args.duration, args.amplitude, bias=args.bias, fs_hz=args.fs)
    ex.to_csv(args.out, column=args.column)
    print(
        f"wrote {args.out}: {ex.t_s.size} samples at {args.fs:g} Hz, {args.f0:g}-{args.f1:g} Hz, "
        f"amplitude {args.amplitude:g} Nm, bias {args.bias:g} Nm"
    )
    return 0


def add_chirp_arguments(p) -> None:
    """The linear chirp's flags, shared by ``rdht chirp`` and ``rdht bench chirp``."""
    add_number(p, "--f0", default=0.0, help="start frequency, Hz (default 0)")
    add_number(p, "--f1", default=100.0, help="end frequency, Hz (default 100)")
    add_number(p, "--duration", default=20.0, help="length, s (default 20)")
    add_number(p, "--amplitude", default=0.5, help="amplitude about the bias, Nm (default 0.5)")
    add_number(p, "--bias", default=0.0, help="constant offset, Nm (default 0)")


def add_arguments(p) -> None:
    """Register the flags of ``rdht chirp`` on its parser ``p``."""
    add_chirp_arguments(p)
    add_number(p, "--fs", default=1000.0, help="sample rate, Hz (default 1000)")
    p.add_argument("--column", default="T_d", help="name of the signal column (default T_d)")
    p.add_argument("--out", required=True, help="CSV file to write (units in <out>.units.json)")
    p.set_defaults(func=_cmd_chirp)
