"""``rdht twin calibrate``: fit the twin's physical parameters to a bench's logs."""

from __future__ import annotations

from rdht.cli.common import UserError, check_out_path, finite, same_file

#: ``rdht twin`` in ``rdht --help``
HELP = "the digital twin: calibrate it to a bench's logs"


def _cmd_twin_calibrate(args) -> int:
    from rdht.twin import fitlogs, twinfile
    from rdht.twin.params import paper_bench

    check_out_path(args.out, (".json",), "--out")
    if args.max_steps < 1:
        raise UserError(f"--max-steps must be >= 1, got {args.max_steps}")
    parsed = [fitlogs.parse_log_argument(a) for a in args.logs]
    for _, path in parsed:
        if same_file(path, args.out):
            raise UserError(f"--out {args.out} is a log this calibration reads; write the twin file elsewhere")
    prior = twinfile.load(args.prior) if args.prior else paper_bench()
    if args.hose_cm is not None:
        from rdht.cli.common import check_hose_cm

        prior = prior.with_hose(check_hose_cm(args.hose_cm, "--hose-cm") / 100.0)
    logs = [fitlogs.read_test_log(kind, path) for kind, path in parsed]
    cal = fitlogs.calibrate(logs, prior, max_steps=args.max_steps)
    twinfile.save(args.out, cal.params, cal.record())
    print(
        f"rdht twin calibrate: {len(logs)} logs, {cal.nfev} replays of them on the twin, {cal.elapsed_s:.1f} s; "
        f"hose {cal.params.transmission.hose_length_m * 100:g} cm"
    )
    print(f"  {'parameter':<48} {'value':>12} {'std. error':>11} {'prior':>12}")
    for name, (v, se) in cal.estimates.items():
        print(f"  {name:<48} {v:12.5g} {se:11.3g} {cal.prior[name]:12.5g}")
    for name, note in cal.undetermined.items():
        print(f"  {name:<48} {'(prior)':>12} {'-':>11} {cal.prior[name]:12.5g}  not determined: {note}")
    for path, rms in cal.rms.items():
        print(f"  fit of {path}: RMS scaled residual {rms:.3g}")
    print(f"wrote {args.out}")
    return 0


def add_arguments(p) -> None:
    """Register the flags of ``rdht twin`` on its parser ``p``."""
    tsub = p.add_subparsers(dest="twin_command", parser_class=type(p))
    c = tsub.add_parser(
        "calibrate",
        help="fit the twin's physical parameters to bench logs; writes a twin file",
        description="Each LOG is KIND:PATH or PATH (a chirp). Kinds: chirp (clamped open-loop chirp: "
        "t, T_d, T_p, optional T_o), static (clamped, a slow large command: t, T_d, T_p, T_o, theta_m, "
        "optional p_A, p_B in bar), backdrive (the link moved, motor off or commanded: t, T_d, T_o, "
        "theta_o in rad, optional T_p). Logs sampled at the twin's 1 kHz. Parameters the logs do not "
        "determine keep their prior and are named; a fit that does not converge writes nothing.",
    )
    c.add_argument("logs", nargs="+", metavar="LOG", help="KIND:PATH or PATH (chirp); .csv, .mat or .npz")
    c.add_argument("--out", required=True, help="twin file to write (twin.json)")
    c.add_argument("--prior", default=None, help="twin file to start from (default: the paper's bench)")
    c.add_argument(
        "--hose-cm", type=finite("--hose-cm"), default=None, help="the logs' hose length, cm (default: the prior's)"
    )
    c.add_argument(
        "--max-steps",
        type=int,
        default=100,
        help="most trial points of the fit (each costs one replay of the logs, its Jacobian one per "
        "parameter); reaching it is non-convergence (default 100)",
    )
    c.set_defaults(func=_cmd_twin_calibrate)
    p.set_defaults(func=lambda args: (_ for _ in ()).throw(UserError("twin needs a command: calibrate")))
