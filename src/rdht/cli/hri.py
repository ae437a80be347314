"""``rdht hri``: what the torque-controlled joint feels like at its output and for which human
arms the coupled system stays stable (:mod:`rdht.control.interaction`)."""

from __future__ import annotations

import dataclasses
import json
import math

from rdht.cli.common import UserError, check_hose_cm, check_out_path, finite, non_negative_int

#: ``rdht hri`` in ``rdht --help``
HELP = "coupled stability with a human: port impedance, stable region, Z-width"


OUTPUT_SIDE_KEYS = (
    "stiffness_nm_per_rad",
    "link_inertia_kgm2",
    "damping_nms_per_rad",
    "interface_stiffness_nm_per_rad",
    "interface_damping_nms_per_rad",
    "handle_inertia_kgm2",
    "motor_inertia_kgm2",
    "motor_damping_nms_per_rad",
    "friction_damping_nms_per_rad",
    "friction_stiffness_nm_per_rad",
    "motor_friction_damping_nms_per_rad",
    "motor_friction_stiffness_nm_per_rad",
)


def _envelope(spec: str):
    """elbow | wrist | a JSON file of ranges, each bound within the documented human ranges."""
    from rdht import _files
    from rdht.control.interaction import ArmEnvelope
    from rdht.twin import human

    if spec in human.ENVELOPES:
        return ArmEnvelope(spec, **human.ENVELOPES[spec])
    d = _files.read_json(spec, "human file", 100_000, "a human file holds three (low, high) ranges")
    if not isinstance(d, dict):
        raise UserError(f"human file {spec}: the top level must be a JSON object")
    ranges = {}
    for key in human.ELBOW:
        rng = d.get(key)
        if not (isinstance(rng, list) and len(rng) == 2):
            raise UserError(f"human file {spec}: {key!r} must be a [low, high] pair, got {rng!r}")
        lo, hi = (human.check_documented(key, x, where=f"human file {spec}: ") for x in rng)
        if not lo <= hi:
            raise UserError(f"human file {spec}: {key} must have low <= high, got [{lo:g}, {hi:g}]")
        ranges[key] = (lo, hi)
    return ArmEnvelope(str(d.get("name", spec)), **ranges)


def _output_side(args):
    """The output side: ``--output-side FILE`` (a JSON object of :class:`OutputSide`'s fields),
    else the twin's for ``--hose-cm``."""
    from rdht import _files
    from rdht.control.interaction import OutputSide
    from rdht.twin.hri import output_side
    from rdht.twin.params import paper_bench

    if args.output_side is not None:
        given = _files.read_json(args.output_side, "output-side file", 100_000, "it holds the output side's numbers")
        if not isinstance(given, dict):
            raise UserError(f"output-side file {args.output_side}: the top level must be a JSON object")
        unknown = sorted(set(given) - set(OUTPUT_SIDE_KEYS))
        if unknown:
            raise UserError(
                f"output-side file {args.output_side}: unknown key {unknown[0]!r} (known: {', '.join(OUTPUT_SIDE_KEYS)})"
            )
        missing = [k for k in OUTPUT_SIDE_KEYS[1:3] if k not in given]
        if "stiffness_nm_per_rad" not in given and "motor_inertia_kgm2" not in given:
            missing.insert(0, "stiffness_nm_per_rad")  # or the motor side, which OutputSide explains
        if missing:
            raise UserError(f"output-side file {args.output_side}: {missing[0]!r} is missing")
        given.setdefault("stiffness_nm_per_rad", None)
        # a rigid grip: interface stiffness null (JSON has no inf)
        vals = {k: math.inf if (v is None and k == "interface_stiffness_nm_per_rad") else v for k, v in given.items()}
        return OutputSide(**vals), f"output side from {args.output_side}"
    v = math.inf if args.velocity_amplitude is None else args.velocity_amplitude
    return output_side(paper_bench(args.hose_cm / 100.0), v), f"the twin's output side ({args.hose_cm:g} cm hose)"


def _cmd_hri(args) -> int:
    from rdht.control import interaction
    from rdht.control.controller import TorqueController

    if args.plant is not None and args.port_frf is not None:
        raise UserError("give either --plant FILE or --port-frf FILE, not both")
    check_hose_cm(args.hose_cm, "--hose-cm")
    if args.velocity_amplitude is not None and not args.velocity_amplitude > 0:
        raise UserError(f"--velocity-amplitude must be > 0 rad/s, got {args.velocity_amplitude:g}")
    if not 2 <= args.grid <= 200:
        raise UserError(f"--grid must lie in 2-200 points per axis, got {args.grid}")
    if args.plot is not None:
        check_out_path(args.plot, (".png", ".svg", ".pdf"), "--plot")
    envelope = _envelope(args.human)
    ctl = TorqueController.load(args.ctl, design_only=True)
    if args.port_frf is not None:
        frf = interaction.read_port_frf(args.port_frf)
        output, _ = _output_side(args)
        report = interaction.analyze_frf(frf, output, envelope, n_grid=args.grid)
        if report.fit_quality == "poor" and not args.allow_poor_fit:
            raise UserError(f"{args.port_frf}: {'; '.join(report.reasons)} (--allow-poor-fit to analyse it anyway)")
    else:
        if args.plant is not None:
            from rdht.model.plantfile import load_plant

            plant = load_plant(args.plant).sampled_plant(ctl.dt)
            source = args.plant
        else:
            plant = ctl.model
            if plant is None:
                raise UserError(f"{args.ctl} has no predictor model; give the plant with --plant plant.json")
            source = f"{args.ctl}'s predictor model"
        output, out_source = _output_side(args)
        model = interaction.JointModel(plant, output)
        report = interaction.analyze(model, ctl, envelope, n_grid=args.grid)
        report = dataclasses.replace(report, source=f"model: {source}, {out_source}")
    d = report.to_dict()
    if args.plot is not None:
        from rdht.paper.hri import plot_report

        plot_report(report, args.plot)
    if args.json:
        print(json.dumps(d, indent=2, allow_nan=False))
        return 0
    n_stable = sum(p["stable"] for p in d["stable_region"])
    bands = ", ".join(f"{lo:.3g}-{hi:.3g} Hz" for lo, hi in d["non_passive_band_hz"]) or "none"
    print(f"source: {d['source']}")
    print(
        f"passive: {'yes' if d['passive'] else 'no'}; min real part {d['min_real_part']:.4g} Nm s/rad at "
        f"{d['freq_hz_at_min']:.3g} Hz; non-passive bands: {bands}"
    )
    print(f"stable with the {envelope.name} envelope: {n_stable} of {len(d['stable_region'])} points")
    unstable = [p for p in d["stable_region"] if not p["stable"]]
    if unstable:
        kmin = min(p["stiffness_nm_per_rad"] for p in unstable)
        bmax = max(p["damping_nms_per_rad"] for p in unstable)
        print(f"  unstable from {kmin:.3g} Nm/rad of arm stiffness, up to {bmax:.3g} Nm s/rad of arm damping")
    for z in d["zwidth"]:
        k = z["max_stiffness_nm_per_rad"]
        print(
            f"Z-width: B = {z['damping_nms_per_rad']:g} Nm s/rad: K max {'none (not passive)' if k is None else f'{k:.4g} Nm/rad'}"
        )
    for z in d.get("zwidth_with_added_damping", []):
        k = z["max_stiffness_nm_per_rad"]
        print(
            f"Z-width with {d['zwidth_added_damping_nms_per_rad']:.3g} Nm s/rad added: B = {z['damping_nms_per_rad']:g}: "
            f"K max {'none' if k is None else f'{k:.4g} Nm/rad'}"
        )
    for n in d["notes"]:
        print(f"note: {n}")
    if "fit_quality" in d:
        print(f"port FRF quality: {d['fit_quality']}" + (f" ({'; '.join(d['reasons'])})" if d["reasons"] else ""))
    return 0


def add_arguments(p) -> None:
    """Register the flags of ``rdht hri`` on its parser ``p``."""
    p.add_argument("ctl", help="ctl.json (rdht tune --save)")
    p.add_argument("--plant", help="plant.json (the SOPDT), default the ctl's model")
    p.add_argument(
        "--output-side",
        help="JSON of the output side (stiffness_nm_per_rad or motor_inertia_kgm2 and motor_damping_nms_per_rad, "
        "link_inertia_kgm2, damping_nms_per_rad, interface_*, handle_inertia_kgm2, friction_* and motor_friction_*), "
        "default the twin's",
    )
    p.add_argument(
        "--port-frf",
        help="a measured port: an FRF file (freq_hz, re, im, coherence; Nm s/rad) or a port-chirp log (t, theta_o, T_o: rdht bench hri-chirp)",
    )
    p.add_argument("--human", default="elbow", help="elbow (default), wrist, or a JSON file of ranges")
    p.add_argument(
        "--hose-cm", type=finite("--hose-cm"), default=150.0, help="the twin's hose for its output side (default 150)"
    )
    p.add_argument(
        "--velocity-amplitude",
        type=finite("--velocity-amplitude"),
        default=None,
        help="output velocity amplitude (rad/s) for the friction's describing function, at Coulomb's limit "
        "(default: viscous only)",
    )
    p.add_argument("--grid", type=non_negative_int("--grid"), default=40, help="region points per axis (default 40)")
    p.add_argument("--allow-poor-fit", action="store_true", help="analyse a port FRF graded poor")
    p.add_argument("--json", action="store_true", help="print the JSON report")
    p.add_argument("--plot", help="figure to write (.png, .svg, .pdf)")
    p.set_defaults(func=_cmd_hri)
