"""Command line: ``rdht tune``, ``rdht demo`` and the other subcommands.

Hz and ms at this edge, SI inside. A user error (bad flag, bad value, bad file) prints one
line ``rdht: error: ...`` and exits with code 2; nothing is written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np


class UserError(Exception):
    """A problem with what the user gave: reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        raise UserError(f"{message} (see '{self.prog} --help')")


def _finite(name: str):
    def conv(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(x):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        return x
    return conv


# ---------------------------------------------------------------------------------------------
# tune
# ---------------------------------------------------------------------------------------------


def _cmd_tune(args) -> int:
    from .analysis import delay_free_margins, delay_mismatch_margins, is_stable
    from .controller import TorqueController
    from .plant import PlantModel
    from .tuning import target_model, tune, tune_discrete

    plant = PlantModel(freq_hz=args.freq_hz, zeta=args.zeta, delay_s=args.delay_ms * 1e-3)
    kb = tune(plant, args.target_freq_hz, args.target_zeta)
    par = kb.to_parallel()
    dt = args.dt_ms * 1e-3
    dpid = tune_discrete(plant, args.target_freq_hz, args.target_zeta, dt)
    margins = delay_free_margins(kb, plant)
    target = target_model(plant, args.target_freq_hz, args.target_zeta)
    dp = plant.discretize(dt)
    ctl = TorqueController(dpid, model=plant, dt=dt)
    dm = delay_mismatch_margins(ctl, search_s=max(20e-3, 4 * plant.delay_s))
    w_ok = {f"{s:+.0%}": is_stable(ctl, PlantModel(freq_hz=plant.freq_hz * (1 + s), zeta=plant.zeta,
                                                 delay_s=plant.delay_s)) for s in (-0.1, 0.1)}
    out = {
        "plant": {"freq_hz": plant.freq_hz, "zeta": plant.zeta, "delay_ms": plant.delay_s * 1e3},
        "target": {"freq_hz": target.freq_hz, "zeta": target.zeta},
        "kp_bar": kb.kb_p, "ki_bar": kb.kb_i, "kd_bar": kb.kb_d, "Tf": kb.tf_s,
        "kp": par.kp, "ki": par.ki, "kd": par.kd,
        "phase_margin_deg": margins.phase_margin_deg, "crossover_hz": margins.crossover_hz,
        "discrete": {"dt_s": dt, "c0": dpid.c0, "r_i": dpid.r_i, "r_f": dpid.r_f, "a": dpid.a,
                     "ki_equivalent": dpid.integral_gain,
                     "tf_equivalent_s": dpid.filter_time_constant_s,
                     "delay_samples": dp.delay_samples + dp.delay_fraction},
        "robustness": {"delay_margin_plus_ms": dm.plus_s * 1e3, "delay_margin_minus_ms": dm.minus_s * 1e3,
                       "delay_margin_searched_ms": dm.search_s * 1e3,
                       "stable_with_freq_error": w_ok},
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"plant (2): w = {plant.freq_hz:g} Hz, zeta = {plant.zeta:g}, tau = {plant.delay_s*1e3:g} ms")
    print(f"target (8): w_t = {target.freq_hz:g} Hz, xi_t = {target.zeta:g}")
    print()
    print("kb-form (6), tuned by (7)       parallel form (5)")
    print(f"  kb_p = {kb.kb_p:<12.6g} Nm/Nm    kp = {par.kp:<12.6g} Nm/Nm")
    print(f"  kb_i = {kb.kb_i:<12.6g} 1/s      ki = {par.ki:<12.6g} 1/s")
    print(f"  kb_d = {kb.kb_d:<12.6g} s        kd = {par.kd:<12.6g} s")
    print(f"  Tf   = {kb.tf_s:<12.6g} s        Tf = {par.tf_s:<12.6g} s")
    print()
    print(f"delay-free loop C*P_p0: phase margin {margins.phase_margin_deg:.1f} deg at "
          f"{margins.crossover_hz:.2f} Hz")
    tau_ms = plant.delay_s * 1e3
    hi = "+" if dm.plus_s >= dm.search_s - 1e-9 else ""  # "+": no edge found within the search
    print(f"Smith-predictor loop stable for a true plant delay from {tau_ms + dm.minus_s * 1e3:.2f} to "
          f"{tau_ms + dm.plus_s * 1e3:.2f}{hi} ms (model {tau_ms:g} ms); with w off by -10 %: "
          f"{'stable' if w_ok['-10%'] else 'UNSTABLE'}, +10 %: {'stable' if w_ok['+10%'] else 'UNSTABLE'}")
    print(f"discrete design at dt = {args.dt_ms:g} ms (exact ZOH, delay {dp.delay_samples + dp.delay_fraction:g}"
          f" samples): c0 = {dpid.c0:.6g}, r_i = {dpid.r_i:.6g}, r_f = {dpid.r_f:.6g}, a = {dpid.a:.6g}")
    return 0


def _add_tune(sub) -> None:
    p = sub.add_parser("tune", help="gains of equation (7) for a plant and a target")
    p.add_argument("--freq-hz", type=_finite("--freq-hz"), required=True, help="plant natural frequency, Hz")
    p.add_argument("--zeta", type=_finite("--zeta"), required=True, help="plant damping ratio")
    p.add_argument("--delay-ms", type=_finite("--delay-ms"), required=True, help="plant delay, ms")
    p.add_argument("--target-freq-hz", type=_finite("--target-freq-hz"), required=True,
                   help="closed-loop natural frequency, Hz")
    p.add_argument("--target-zeta", type=_finite("--target-zeta"), required=True,
                   help="closed-loop damping ratio")
    p.add_argument("--dt-ms", type=_finite("--dt-ms"), default=1.0, help="sample period, ms (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_tune)


# ---------------------------------------------------------------------------------------------
# demo: design + closed-loop check on the paper's plant
# ---------------------------------------------------------------------------------------------


def _cmd_demo(args) -> int:
    from . import analysis
    from .controller import TorqueController
    from .plant import PlantModel
    from .tuning import target_model, tune

    plant = PlantModel.from_table1(args.hose_cm)
    n = int(0.2 / 1e-3)
    r = np.ones(n)
    target = target_model(plant, args.target_freq_hz, args.target_zeta)
    t_fine = np.arange(0, 0.2, 1e-5)
    mt = analysis.step_metrics(t_fine, target.step_response(t_fine))
    print(f"plant (Table I, {args.hose_cm} cm): w = {plant.freq_hz} Hz, zeta = {plant.zeta}, "
          f"tau = {plant.delay_s*1e3} ms; target w_t = {args.target_freq_hz} Hz, xi_t = {args.target_zeta}")
    print(f"{'loop':<34}{'overshoot %':>12}{'settling ms':>13}{'RMS vs G_t':>12}")
    print(f"{'target G_t (8)':<34}{mt.overshoot_percent:>12.2f}{mt.settling_time_s*1e3:>13.1f}{0.0:>12.4f}")
    cases = [
        ("open loop (T_d = T_sp)", None),
        ("Smith + PID, exact discrete design", TorqueController.design(plant, args.target_freq_hz, args.target_zeta)),
        ("Smith + PID, Tustin of (5)", TorqueController(tune(plant, args.target_freq_hz, args.target_zeta), model=plant)),
        ("Smith + PID, delay rounded", _quiet(lambda: TorqueController.design(
            plant, args.target_freq_hz, args.target_zeta, delay_handling="round"))),
        ("PID without predictor", TorqueController.design(plant, args.target_freq_hz, args.target_zeta, smith=False)),
    ]
    t = np.arange(n) * 1e-3
    ref = target.step_response(t)
    for name, ctl in cases:
        y = plant.discretize(1e-3).simulate(r) if ctl is None else analysis.simulate_loop(ctl, plant, r).output
        m = analysis.step_metrics(t, y)
        rms = float(np.sqrt(np.mean((y - ref) ** 2)))
        settle = "not settled" if not math.isfinite(m.settling_time_s) else f"{m.settling_time_s*1e3:.1f}"
        print(f"{name:<34}{m.overshoot_percent:>12.2f}{settle:>13}{rms:>12.4f}")
    return 0


def _quiet(make):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return make()


def _add_demo(sub) -> None:
    p = sub.add_parser("demo", help="design on a Table I plant and compare closed loops")
    p.add_argument("--hose-cm", type=int, default=150, choices=[100, 150, 200])
    p.add_argument("--target-freq-hz", type=_finite("--target-freq-hz"), default=25.0)
    p.add_argument("--target-zeta", type=_finite("--target-zeta"), default=math.sqrt(0.5))
    p.set_defaults(func=_cmd_demo)


# ---------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="rdht", description="Torque control of rolling-diaphragm hydrostatic transmissions")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    _add_tune(sub)
    _add_demo(sub)
    for extra in _extra_commands():
        extra(sub)
    return parser


def _extra_commands() -> list:
    from .cli_bench import add_bench, add_reproduce
    from .cli_ident import add_chirp, add_identify

    return [add_reproduce, add_identify, add_chirp, add_bench]


def main(argv: list[str] | None = None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if getattr(args, "func", None) is None:
            parser.print_help()
            return 2
        return int(args.func(args) or 0)
    except BrokenPipeError:  # output piped into e.g. head: not an error of the user's
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except UserError as exc:
        print(f"rdht: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        msg = exc.args[0] if exc.args else str(exc)
        print(f"rdht: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
