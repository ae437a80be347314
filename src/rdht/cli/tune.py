"""``rdht tune``: gains of equation (7) for a plant and a target, with the loop's robustness."""

from __future__ import annotations

import json
import sys

from rdht.cli.common import UserError, add_json_flag, add_number, check_out_path, same_file

#: ``rdht tune`` in ``rdht --help``
HELP = "gains of equation (7) for a plant and a target"
#: what ``rdht tune --help`` says first
DESCRIPTION = (
    "Design the controller for a plant (from --plant plant.json or the flags) and a "
    "closed-loop target. The discrete controller that runs is u[k] = c0 e[k] + i[k] + "
    "f[k], i[k+1] = i[k] + r_i e[k], f[k+1] = a f[k] + r_f e[k]."
)


def _plant(args):
    """(plant, convention, delay as given in s, plant file or None): the plant in the sampled
    convention at the controller's period, and where it came from."""
    from rdht.model.plant import PlantModel
    from rdht.model.plantfile import load_plant

    dt = args.dt_ms * 1e-3
    flags = [args.freq_hz, args.zeta, args.delay_ms]
    if args.plant is not None:
        if any(v is not None for v in flags) or args.delay_convention is not None:
            raise UserError(
                "give either --plant FILE (it carries its own delay convention) or "
                "--freq-hz/--zeta/--delay-ms [--delay-convention], not both"
            )
        pf = load_plant(args.plant)
        quality = pf.fit.get("fit_quality") if isinstance(pf.fit, dict) else None
        if quality == "poor":
            reasons = "; ".join(str(r) for r in pf.fit.get("reasons", [])) or "no reason recorded"
            print(
                f"rdht: warning: {args.plant} holds a fit marked poor ({reasons}); the design is only "
                "as good as that model",
                file=sys.stderr,
            )
        return pf.sampled_plant(dt), pf.convention, pf.plant.delay_s, pf
    if any(v is None for v in flags):
        raise UserError("--freq-hz, --zeta and --delay-ms are required without --plant")
    if not args.delay_ms >= 0:
        raise UserError(f"--delay-ms must be >= 0, got {args.delay_ms!r}")
    convention = args.delay_convention or "continuous"
    if convention == "continuous":  # as Table I prints it: the API's PlantModel.from_table1 does the same
        plant = PlantModel.from_continuous(args.freq_hz, args.zeta, args.delay_ms * 1e-3, dt)
    else:
        plant = PlantModel(freq_hz=args.freq_hz, zeta=args.zeta, delay_s=args.delay_ms * 1e-3)
    return plant, convention, args.delay_ms * 1e-3, None


def _cmd_tune(args) -> int:
    from rdht import workflow
    from rdht.cli.identify import poor_fit_message
    from rdht.control.controller import DT_RANGE_S

    lo, hi = (x * 1e3 for x in DT_RANGE_S)
    if not (lo <= args.dt_ms <= hi):
        raise UserError(f"--dt-ms must lie in [{lo:g}, {hi:g}] ms, got {args.dt_ms!r}")
    if args.save is not None:
        check_out_path(args.save, (".json",), "--save")
        if same_file(args.save, args.plant):
            raise UserError(f"--save {args.save} is the --plant file this design reads; name another file")
    plant, convention, delay_given_s, plant_file = _plant(args)
    try:
        report = workflow.tune_report(
            plant,
            args.target_freq_hz,
            args.target_zeta,
            args.dt_ms * 1e-3,
            structure=args.structure,
            convention=convention,
            delay_given_s=delay_given_s,
            plant_file=plant_file,
            plant_path=args.plant,
            frf_path=args.frf,
            frf_input=args.frf_input,
            frf_output=args.frf_output,
            allow_poor_fit=args.allow_poor_fit,
        )
    except workflow.PoorFitError as exc:
        raise UserError(f"--frf {poor_fit_message(exc)}") from None
    for note in report.notes:
        print(f"rdht: note: {note}", file=sys.stderr)
    if report.refusal is not None and args.save is not None and not args.force:
        raise UserError(f"not saved: {report.refusal}; --force saves it anyway")
    if args.save is not None:
        report.controller.save(args.save)
    for w in report.messages(saved=args.save is not None):
        print(f"rdht: warning: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(report.to_dict(saved=args.save), indent=2, allow_nan=False))
    else:
        print(report.to_text(saved=args.save))
    return 0


def add_arguments(p) -> None:
    """Register the flags of ``rdht tune`` on its parser ``p``."""
    p.add_argument(
        "--plant",
        metavar="PLANT_JSON",
        help="plant.json from 'rdht identify --save' (carries "
        "its own delay convention); replaces --freq-hz/--zeta/--delay-ms",
    )
    add_number(p, "--freq-hz", help="plant natural frequency, Hz")
    add_number(p, "--zeta", help="plant damping ratio")
    add_number(
        p,
        "--delay-ms",
        help="plant delay, ms, in the convention of --delay-convention (default continuous, "
        "as the paper's Table I: 3.75 ms for the 150 cm hose)",
    )
    p.add_argument(
        "--delay-convention",
        choices=("continuous", "sampled"),
        default=None,
        help="continuous (default): the delay includes the zero-order hold's half sample, as "
        "in Table I; sampled: the pure delay of the ZOH-sampled model, as 'rdht identify' "
        "reports; sampled = continuous - dt/2",
    )
    add_number(
        p,
        "--target-freq-hz",
        required=True,
        help="closed-loop natural frequency, Hz, below Nyquist (at or above the plant's: a warning)",
    )
    add_number(p, "--target-zeta", required=True, help="closed-loop damping ratio, in [0.1, 10]")
    add_number(p, "--dt-ms", default=1.0, help="sample period, ms, in [0.001, 1000] (default 1)")
    from rdht.control.structures import STRUCTURES

    p.add_argument(
        "--structure",
        choices=("auto", *STRUCTURES),
        default="smith",
        help="controller structure (default smith, the paper's; filtered_smith rejects input "
        "disturbances without the plant's ringing, warned when less robust than smith; auto: the "
        "best disturbance rejection never less robust than smith, with F designed for this plant); "
        "every structure is reported side by side",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="save a design that is unstable on its own model, outside the targets a measured FRF "
        "certifies, or (without one) not robust to a 10 %% plant frequency error (default: exit 2, "
        "nothing written)",
    )
    p.add_argument(
        "--frf",
        metavar="LOG_OR_FRF",
        default=None,
        help="measured log or FRF file: warn when the target exceeds the robust maximum it "
        "certifies (default: the FRF stored in --plant)",
    )
    p.add_argument(
        "--allow-poor-fit",
        action="store_true",
        help="certify from an --frf whose fit cannot be trusted instead of exiting with code 2",
    )
    p.add_argument("--frf-input", default="T_d", help="input column of --frf (default T_d)")
    p.add_argument("--frf-output", default="T_p", help="output column of --frf (default T_p)")
    p.add_argument("--save", metavar="CTL_JSON", help="write the controller as ctl.json (for 'rdht export')")
    add_json_flag(p)
    p.set_defaults(func=_cmd_tune)
