"""``rdht identify``: FRF and second-order-plus-delay fit of a log or an FRF file."""

from __future__ import annotations

import json
import os
import sys

from rdht import _files
from rdht._validate import InputError
from rdht.cli.common import (
    UserError,
    add_columns,
    add_fit_band,
    add_json_flag,
    add_number,
    check_out_path,
    fit_band,
    same_file,
)

#: ``rdht identify`` in ``rdht --help``
HELP = "FRF and second-order-plus-delay fit from a log"


def _cmd_identify(args) -> int:
    band = fit_band(args)
    if args.input == args.output:
        raise UserError(f"--input and --output must name different columns, both are {args.input!r}")
    if args.fs is not None and not args.fs > 0:
        raise UserError(f"--fs must be a sample rate > 0 Hz, got {args.fs:g}")
    if args.segment_s is not None and not args.segment_s > 0:
        raise UserError(f"--segment-s must be a segment length > 0 s, got {args.segment_s:g}")
    if args.plot:
        check_out_path(args.plot, (".png",), "--plot")
    if args.save:
        check_out_path(args.save, (".json",), "--save")
    from rdht.ident.excitation import units_path

    for flag, out in (("--save", args.save), ("--plot", args.plot)):
        for what, inp in (("the log", args.log), ("the log's units sidecar", units_path(args.log))):
            if same_file(out, inp):
                raise UserError(f"{flag} {out} is {what} this identification reads; write to another file")
    from rdht import workflow  # scipy.signal: only when identifying

    try:
        found = workflow.identify_plant(
            args.log,
            args.input,
            args.output,
            band,
            time_column=args.time_column,
            fs_hz=args.fs,
            model=args.model,
            free_gain=args.free_gain,
            segment_s=args.segment_s,
            fill_gaps=args.fill_gaps,
            allow_poor_fit=args.allow_poor_fit,
        )
    except workflow.PoorFitError as exc:
        raise UserError(poor_fit_message(exc)) from None
    except InputError as exc:
        if "non-finite value" in str(exc) and not args.fill_gaps:
            raise UserError(f"{exc} (--fill-gaps interpolates short runs of lost samples)") from None
        raise
    res = found.result
    if res.log is not None and res.log.filled:
        filled = ", ".join(f"{n} in {c!r}" for c, n in res.log.filled.items())
        print(
            f"rdht: warning: {args.log}: lost samples filled by interpolation ({filled}); "
            "the FRF is biased where they cluster",
            file=sys.stderr,
        )
    out = res.as_dict()
    out["source"] = args.log
    out["source_sha256"] = res.source["sha256"]
    if args.plot:
        from rdht.paper import plots

        plot_frf = res.coherence_frf if res.coherence_frf is not None else res.frf
        with _files.atomic_path(args.plot) as tmp:  # a unique temporary name, then a rename
            plots.save(plots.bode_fit(plot_frf, res.fit, title=os.path.basename(args.log)), tmp)
        out["plot"] = args.plot
    if args.save:
        found.plant_file.save(args.save)
        out["saved"] = args.save
    if args.json:
        print(json.dumps(out, indent=2, allow_nan=False))
        return 0
    print(workflow.identification_text(found, args.log, plot=args.plot, saved=args.save))
    return 0


def poor_fit_message(exc) -> str:
    """The one-line refusal of a poor fit, with the flags that change it."""
    hint = "--allow-poor-fit keeps it"
    if exc.static_gain:
        hint = "--free-gain fits the static gain; " + hint
    return f"{exc} ({hint})"


def add_arguments(p) -> None:
    """Register the flags of ``rdht identify`` on its parser ``p``."""
    p.add_argument("log", help="log file (.csv with header, .mat, .npz) or FRF file (freq_hz, re, im)")
    add_columns(p)
    add_fit_band(p)
    p.add_argument("--time-column", default="t", help="time column in s (default t)")
    add_number(p, "--fs", default=None, help="sample rate in Hz if there is no time column (with one, they must agree)")
    p.add_argument(
        "--model",
        choices=["sampled", "continuous"],
        default=None,
        help="delay convention of the model: sampled (the exactly ZOH-sampled model, what the predictor "
        "uses) or continuous (the paper's Table I, includes the hold's half sample); default: "
        "sampled for logs, continuous for FRF files",
    )
    p.add_argument("--free-gain", action="store_true", help="fit the static gain too")
    add_number(p, "--segment-s", default=None, help="Welch segment length in s (default: whole record)")
    add_json_flag(p)
    p.add_argument("--plot", default=None, help="write a Bode plot of data and fit with coherence (.png)")
    p.add_argument(
        "--save",
        default=None,
        metavar="PLANT.json",
        help="write the identified plant as plant.json (read by 'rdht tune --plant')",
    )
    p.add_argument(
        "--fill-gaps",
        action="store_true",
        help="interpolate short runs of non-finite samples (lost samples of an 'rdht run' log: at most "
        "10 in a row, 10 %% of the rows) instead of refusing the log",
    )
    p.add_argument(
        "--allow-poor-fit",
        action="store_true",
        help="keep a fit that cannot be trusted (at a bound, undetermined, large residual, "
        "little coherent data) instead of exiting with code 2",
    )
    p.set_defaults(func=_cmd_identify)
