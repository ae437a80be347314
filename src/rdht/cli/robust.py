"""``rdht robust``: robustness certificate of the Smith-predictor loop from a measured FRF, and
the fastest target it certifies (per controller structure)."""

from __future__ import annotations

import json

from rdht.cli.common import (
    UserError,
    add_band,
    add_columns,
    add_fit_band,
    add_json_flag,
    add_number,
    check_band,
    check_out_path,
    check_positive,
    fit_band,
)

#: ``rdht robust`` in ``rdht --help``
HELP = "robustness certificate and the fastest safe target, from a measured FRF"


def _cmd_robust(args) -> int:

    band = fit_band(args)
    fband = check_band(args.frf_band, "--frf-band", open_low=True)
    check_positive(args.target_zeta, "--target-zeta")
    check_positive(args.dt_ms, "--dt-ms")
    if args.target_freq_hz is not None:
        check_positive(args.target_freq_hz, "--target-freq-hz")
    if not args.safety >= 1.0:
        raise UserError(f"--safety must be >= 1 (the index must stay below 1 / safety), got {args.safety:g}")
    if not args.delay_error_ms >= 0:
        raise UserError(f"--delay-error-ms must be >= 0, got {args.delay_error_ms:g}")
    if not args.sigmas >= 0:
        raise UserError(f"--sigmas must be >= 0, got {args.sigmas:g}")
    if args.averages is not None and args.averages < 1:
        raise UserError(f"--averages must be >= 1, got {args.averages}")
    if args.plot:
        check_out_path(args.plot, (".png",), "--plot")
    from rdht import workflow
    from rdht.cli.identify import poor_fit_message

    common = dict(
        target_freq_hz=args.target_freq_hz,
        delay_error_s=args.delay_error_ms * 1e-3,
        safety=args.safety,
        sigmas=args.sigmas,
        n_averages=args.averages,
    )
    if args.log.lower().endswith(".json"):  # a plant.json: its stored FRF, no log read
        from rdht.model.plantfile import load_plant

        pf = load_plant(args.log)
        if pf.fit.get("fit_quality") == "poor" and not args.allow_poor_fit:
            reasons = "; ".join(str(r) for r in pf.fit.get("reasons", [])) or "no reason recorded"
            raise UserError(f"{args.log}: holds a fit marked poor ({reasons}); --allow-poor-fit certifies it anyway")
        cert = workflow.certify_plant(pf, args.target_zeta, args.dt_ms * 1e-3, frf_band_hz=fband, **common)
    else:
        try:
            cert = workflow.certify_log(
                args.log,
                args.input,
                args.output,
                args.target_zeta,
                args.dt_ms * 1e-3,
                band_hz=band,
                frf_band_hz=fband,
                time_column=args.time_column,
                fs_hz=args.fs,
                allow_poor_fit=args.allow_poor_fit,
                **common,
            )
        except workflow.PoorFitError as exc:
            raise UserError(poor_fit_message(exc)) from None
    out = cert.to_dict()
    out["source"] = args.log
    if args.plot:
        from rdht.paper import beyond, plots

        plots.save(beyond.robust_figure(cert), args.plot)
        out["plot"] = args.plot
    if args.json:
        print(json.dumps(out, indent=2))
        return 0

    print(workflow.certificate_text(cert, args.log, plot=args.plot))
    return 0


def add_arguments(p) -> None:
    """Register the flags of ``rdht robust`` on its parser ``p``."""
    p.add_argument(
        "log",
        help="log file (.csv with header, .mat, .npz), FRF file (freq_hz, re, im[, coherence]) or "
        "plant.json from 'rdht identify --save' (certified from the FRF it stores)",
    )
    add_columns(p)
    add_number(p, "--target-zeta", required=True, help="closed-loop damping xi_t")
    add_number(p, "--target-freq-hz", default=25.0, help="target whose index is reported, Hz (default 25, the paper's)")
    add_fit_band(p)
    add_band(
        p,
        "--frf-band",
        default=[1.0, 100.0],
        help="band in Hz where the FRF is trusted as a measurement (default 1 100, the chirp's)",
    )
    add_number(p, "--delay-error-ms", default=0.0, help="uncertainty of the model delay, ms (default 0)")
    add_number(p, "--safety", default=1.2, help="safety factor: certified while index <= 1/safety (default 1.2)")
    add_number(p, "--sigmas", default=2.0, help="confidence band of the FRF, in standard errors (default 2)")
    p.add_argument(
        "--averages", type=int, default=None, help="spectral averages behind an FRF file's coherence (default: 1)"
    )
    add_number(
        p,
        "--dt-ms",
        default=1.0,
        help="sample period of the loop, ms, for an FRF file (default 1; a log gives its own)",
    )
    p.add_argument("--time-column", default="t", help="time column in s (default t)")
    add_number(p, "--fs", default=None, help="sample rate in Hz if there is no time column")
    p.add_argument(
        "--allow-poor-fit",
        action="store_true",
        help="certify from a fit that cannot be trusted (as 'rdht identify' refuses it) instead of exiting with code 2",
    )
    add_json_flag(p)
    p.add_argument("--plot", default=None, help="write the certificate's figure (.png)")
    p.set_defaults(func=_cmd_robust)
