"""``rdht reproduce``: every figure and table of the paper, regenerated on the twin."""

from __future__ import annotations

from rdht.cli.common import UserError, add_twin_argument, twin_params

#: ``rdht reproduce`` in ``rdht --help``
HELP = "every figure and table of the paper, regenerated on the twin"


def _cmd_reproduce(args) -> int:
    import os

    from rdht.paper.reproduce import run

    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    out = os.path.abspath(args.out)
    if not os.path.isdir(os.path.dirname(out)):
        raise UserError(f"--out {args.out}: parent directory {os.path.dirname(out)} does not exist")
    if os.path.exists(out) and not os.path.isdir(out):
        raise UserError(f"--out {args.out}: exists and is not a directory")
    twin = twin_params(args) if args.twin else None
    m = run(out, quick=args.quick, seed=args.seed, progress=not args.no_progress, twin=twin)
    comps = m["comparisons"]
    n_pass = sum(c["pass"] for c in comps)
    print(
        f"rdht reproduce{' --quick' if args.quick else ''}: {m['run_time_s']:.1f} s, "
        f"{n_pass}/{len(comps)} comparisons with the paper within tolerance"
    )
    print(f"{'hose':>6} {'w Hz':>8} {'(paper)':>8} {'zeta':>8} {'(paper)':>8} {'tau ms':>8} {'(paper)':>8}")
    for row in m["table1"]:
        p = row["paper"]
        print(
            f"{row['hose_cm']:>4}cm {row['freq_hz']:8.2f} {p['freq_hz']:8.2f} {row['zeta']:8.4f} {p['zeta']:8.4f} "
            f"{row['delay_ms']:8.2f} {p['delay_ms']:8.2f}"
        )
    for c in comps:
        if not c["pass"]:
            rep = c["reproduced"]
            rep = f"{rep:.4g}" if isinstance(rep, float) else rep
            print(
                f"  differs: {c['quantity']}: paper {c['paper']}, twin {rep} (tolerance {c['tolerance']}); cause: {c['cause']}"
            )
    print(f"outputs in {out}: report.html, report.md, metrics.json, fig3-9 PNG and CSV data")
    return 0


def add_arguments(p) -> None:
    """Register the flags of ``rdht reproduce`` on its parser ``p``."""
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--quick", action="store_true", help="short chirps and few repetitions (seconds)")
    p.add_argument("--seed", type=int, default=0, help="seed of the twin's sensor noise (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_twin_argument(p)
    p.set_defaults(func=_cmd_reproduce)
