"""``rdht bench``: experiments on the digital twin that write the logs a real bench gives."""

from __future__ import annotations

import math

from rdht.cli.chirp import add_chirp_arguments
from rdht.cli.common import (
    UserError,
    add_number,
    add_twin_with_hose,
    check_chirp_size,
    check_out_path,
    non_negative_int,
    twin_params,
)

#: ``rdht bench`` in ``rdht --help``
HELP = "experiments on the digital twin of the paper's bench"


def _cmd_bench_chirp(args) -> int:
    from rdht.ident.excitation import chirp
    from rdht.twin import Bench, clamped

    check_out_path(args.out, (".csv",), "--out")
    if args.hose_cm is not None:
        if not (args.hose_cm > 0 and math.isfinite(args.hose_cm)):
            raise UserError(f"--hose-cm must be a positive length in cm, got {args.hose_cm:g}")
        if args.hose_cm < 10 or args.hose_cm > 2000:
            raise UserError(f"--hose-cm must lie between 10 and 2000 cm (the twin is lumped), got {args.hose_cm:g}")
    if args.duration <= 0 or args.duration > 3600:
        raise UserError(f"--duration must lie in (0, 3600] s, got {args.duration:g}")
    check_chirp_size(args)
    if abs(args.bias) + abs(args.amplitude) > 19.6:
        raise UserError(
            f"--bias + --amplitude = {abs(args.bias) + abs(args.amplitude):g} Nm exceeds the "
            f"motor's 19.6 Nm peak torque"
        )
    params = twin_params(args, args.hose_cm)
    hose_cm = params.transmission.hose_length_m * 100.0
    ex = chirp(args.f0, args.f1, args.duration, args.amplitude, bias=args.bias, fs_hz=1.0 / params.sample_period_s)
    if args.scenario is not None:
        from rdht.twin.scenarios import resolve, run_open_loop

        log = run_open_loop(resolve(args.scenario, hose_cm=args.hose_cm), ex.value, seed=args.seed, noise=args.noise)
    else:
        bench = Bench(params, seed=args.seed, noise=args.noise)
        log = bench.run(clamped(params), commands=ex.value)
    log.to_csv(args.out)
    print(
        f"wrote {args.out}: clamped open-loop chirp {args.f0:g}-{args.f1:g} Hz, {args.duration:g} s, "
        f"amplitude {args.amplitude:g} Nm, bias {args.bias:g} Nm, hose {hose_cm:g} cm, "
        f"{'twin ' + args.twin + ', ' if args.twin else ''}"
        f"{'seed ' + str(args.seed) if args.noise else 'noise-free'}"
    )
    return 0


def _cmd_bench_hri_chirp(args) -> int:
    from rdht.control.controller import TorqueController
    from rdht.twin import Bench
    from rdht.twin.hri import hri_chirp, write_hri_log
    from rdht.twin.params import paper_bench

    check_out_path(args.out, (".csv",), "--out")
    if not (args.hose_cm > 0 and 10 <= args.hose_cm <= 2000):
        raise UserError(f"--hose-cm must lie between 10 and 2000 cm (the twin is lumped), got {args.hose_cm:g}")
    if args.duration <= 0 or args.duration > 3600:
        raise UserError(f"--duration must lie in (0, 3600] s, got {args.duration:g}")
    if not 0 < args.velocity_amplitude <= 10:
        raise UserError(f"--velocity-amplitude must lie in (0, 10] rad/s, got {args.velocity_amplitude:g}")
    if abs(args.setpoint) > 19.6:
        raise UserError(f"--setpoint {args.setpoint:g} Nm exceeds the motor's 19.6 Nm peak torque")
    ctl = TorqueController.load(args.ctl)
    params = paper_bench(args.hose_cm / 100.0)
    bench = Bench(params, seed=args.seed, noise=args.noise)
    log = hri_chirp(bench, ctl, args.f0, args.f1, args.duration, args.velocity_amplitude, args.setpoint)
    write_hri_log(log, args.out)
    print(
        f"wrote {args.out}: output moved by a {args.f0:g}-{args.f1:g} Hz log chirp ({args.velocity_amplitude:g} rad/s), "
        f"{args.duration:g} s, controller {args.ctl} holding {args.setpoint:g} Nm, hose {args.hose_cm:g} cm"
    )
    return 0


def add_arguments(p) -> None:
    """Register the flags of ``rdht bench`` on its parser ``p``."""
    bsub = p.add_subparsers(dest="experiment", parser_class=type(p))
    c = bsub.add_parser("chirp", help="clamped open-loop identification chirp; writes a log CSV")
    add_twin_with_hose(c)
    add_chirp_arguments(c)
    c.add_argument(
        "--seed", type=non_negative_int("--seed"), default=0, help="seed of the sensor errors and noise (default 0)"
    )
    c.add_argument(
        "--scenario",
        default=None,
        help="the twin's parameters follow a scenario: posture, warmup, delay-step, steady, or a file (.json)",
    )
    c.add_argument("--noise", action="store_true", default=True, help="realistic sensors (default)")
    c.add_argument("--no-noise", dest="noise", action="store_false", help="ideal sensors")
    c.add_argument(
        "--out", required=True, help="log CSV to write (t, T_d, T_p, T_o, p_A, p_B, theta_m; units in <out>.units.json)"
    )
    c.set_defaults(func=_cmd_bench_chirp)
    h = bsub.add_parser("hri-chirp", help="the output moved by a chirp while a controller holds its setpoint")
    h.add_argument("ctl", help="ctl.json of the controller that runs")
    add_number(h, "--hose-cm", default=150.0, help="hose length, cm, 10-2000 (default 150)")
    add_number(h, "--f0", default=1.0, help="start frequency, Hz (default 1)")
    add_number(h, "--f1", default=150.0, help="end frequency, Hz (default 150)")
    add_number(h, "--duration", default=20.0, help="s (default 20)")
    add_number(h, "--velocity-amplitude", default=0.3, help="output velocity amplitude, rad/s (default 0.3)")
    add_number(h, "--setpoint", default=0.0, help="torque setpoint held, Nm (default 0)")
    h.add_argument(
        "--seed", type=non_negative_int("--seed"), default=0, help="seed of the sensor errors and noise (default 0)"
    )
    h.add_argument("--no-noise", dest="noise", action="store_false", default=True, help="ideal sensors")
    h.add_argument(
        "--out", required=True, help="log CSV (t, setpoint, T_d, T_p, T_o, theta_o; units in <out>.units.json)"
    )
    h.set_defaults(func=_cmd_bench_hri_chirp)
    p.set_defaults(func=lambda args: (_ for _ in ()).throw(UserError("bench needs an experiment: chirp or hri-chirp")))
