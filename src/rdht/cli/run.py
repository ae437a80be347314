"""``rdht run``: the 1 kHz controller on a bench over UDP, or on the twin in real time."""

from __future__ import annotations

import sys
import traceback

from rdht import _files
from rdht.cli.common import (
    UserError,
    add_number,
    add_twin_argument,
    check_hose_cm,
    check_out_path,
    check_positive,
    check_rt_priority,
    non_negative_int,
    same_file,
    twin_params,
)
from rdht.model.constants import MOTOR_PEAK_TORQUE_NM

#: ``rdht run`` in ``rdht --help``
HELP = "run the controller (or an open-loop experiment) on a bench over UDP or on the twin"
#: what ``rdht run --help`` says first
DESCRIPTION = (
    "Exit codes: 0 completed, 2 bad input, 3 watchdog (the device went silent), "
    "4 error during the run, 5 saturation (the command stayed at the torque limit), 6 no measurement "
    "from the device within --connect-timeout, 130 SIGINT, 143 SIGTERM, 129 SIGHUP; every stop "
    "sends the safe output to the device and writes the log and the statistics."
)


def _check_outputs(args) -> None:
    """A run must not overwrite what it reads (``--stats-json ctl.json`` replaced the controller),
    nor one output another (``--stats-json x.csv.units.json`` replaced the log's sidecar)."""
    from rdht.ident.excitation import units_path

    inputs = {"the controller file": args.ctl}
    if args.setpoint.startswith("file:"):
        inputs["the setpoint file"] = args.setpoint[len("file:") :]
        inputs["the setpoint file's units sidecar"] = units_path(inputs["the setpoint file"])
    outputs = {"--stats-json": args.stats_json}
    if args.log:
        outputs["--log"] = args.log
        outputs["--log's units sidecar"] = units_path(args.log)
    for flag, out in outputs.items():
        for what, inp in inputs.items():
            if same_file(out, inp):
                raise UserError(f"{flag} {out} is {what} this run reads; write the output to another file")
    named = [(flag, out) for flag, out in outputs.items() if out]
    for i, (flag, out) in enumerate(named):
        for other, out2 in named[i + 1 :]:
            if same_file(out, out2):
                raise UserError(f"{flag} {out} is also {other}: the run writes both, give them different names")


def _cmd_run(args) -> int:
    from rdht.run import runner as rn
    from rdht.run.setpoints import parse_setpoint

    _check_flags(args, rn)
    try:
        io = rn.parse_io(args.io)
    except ValueError as exc:
        raise UserError(f"--io: {exc}") from None
    if io.kind == "twin":
        check_hose_cm(io.hose_cm, "--io twin:HOSE_CM")
    elif args.twin is not None:
        raise UserError(f"--twin {args.twin} applies to --io twin only, not to {args.io}")
    adapt = _adapt_settings(args, io)
    device = None
    if args.device is not None:
        if io.kind != "udp":
            raise UserError(f"--device applies to --io udp:HOST:PORT only, got --io {args.io}")
        try:
            device = rn.parse_device(args.device)
        except ValueError as exc:
            raise UserError(f"--device: {exc}") from None
    law = _control_law(args, adapt, rn)
    if args.duration is None and not args.setpoint.startswith("file:"):
        raise UserError("--duration is needed (only a file: setpoint has a length of its own)")
    try:
        sp = parse_setpoint(args.setpoint, args.duration, law.dt)
    except ValueError as exc:
        raise UserError(f"--setpoint: {exc}") from None
    link = _link(args, io, device, law, rn)
    try:
        runner = rn.Runner(
            law,
            sp,
            link,
            watchdog_s=args.watchdog_ms * 1e-3,
            log_path=args.log,
            rt_priority=args.rt_priority,
            status=None,
            io_text=str(io),
            connect_timeout_s=args.connect_timeout,
            max_saturation_s=args.max_saturation_ms * 1e-3,
            stats_path=args.stats_json,
        )
    except ValueError as exc:
        if io.kind == "udp":
            link.close()
        raise UserError(str(exc)) from None
    if adapt is not None:
        law.start()  # the estimator process; the runner's statistics call law.finish()
    # the runner holds the ending signals during the run and until its log and statistics are
    # written; one arriving after that, while the summary is printed, ends as an interrupt
    with _files.signals_interrupt():
        try:
            stats = runner.run()
        finally:
            if io.kind == "udp":
                link.close()
            if adapt is not None:
                law.stop()  # idempotent: the runner's statistics have stopped it already
        return _report(args, stats)


def _check_flags(args, rn) -> None:
    """The flags that need no file read: the controller or --open-loop, the outputs, the
    watchdog, timeouts, limits and priority (``args.torque_limit`` defaulted to the motor's
    peak); the warning of a watchdog too long for the protocol's command window."""
    if args.open_loop and args.ctl is not None:
        raise UserError(
            f"--open-loop sends the setpoint as the motor command and takes no controller file, got {args.ctl}"
        )
    if not args.open_loop and args.ctl is None:
        raise UserError("give a controller file (ctl.json from 'rdht tune --save') or --open-loop")
    if args.log:
        check_out_path(args.log, (".csv",), "--log")
    if args.stats_json:
        check_out_path(args.stats_json, (".json",), "--stats-json")
    _check_outputs(args)
    check_positive(args.watchdog_ms, "--watchdog-ms")
    check_positive(args.connect_timeout, "--connect-timeout", "s")
    if args.watchdog_ms * 1e-3 > rn.MAX_WAIT_S:
        raise UserError(f"--watchdog-ms must be at most {rn.MAX_WAIT_S * 1e3:g} ms, got {args.watchdog_ms:g}")
    if args.connect_timeout > rn.MAX_WAIT_S:
        raise UserError(f"--connect-timeout must be at most {rn.MAX_WAIT_S:g} s, got {args.connect_timeout:g}")
    from rdht.run.protocol import COMMAND_WINDOW_S

    if args.io.startswith("udp:") and 2 * args.watchdog_ms * 1e-3 >= COMMAND_WINDOW_S:
        print(
            f"rdht run: warning: --watchdog-ms {args.watchdog_ms:g} is not under half the protocol's command "
            f"window ({COMMAND_WINDOW_S * 1e3:g} ms): after a watchdog trip, a device with that window may not "
            "apply the safe stop (it answers a measurement as old as the watchdog)",
            file=sys.stderr,
        )
    check_positive(args.max_saturation_ms, "--max-saturation-ms")
    if args.duration is not None:
        check_positive(args.duration, "--duration", "s")
    if args.torque_limit is not None and not args.open_loop:
        raise UserError(
            "--torque-limit applies to --open-loop only; a controller's limit is the torque_limit_nm "
            f"of its file ({args.ctl})"
        )
    if args.torque_limit is None:
        args.torque_limit = MOTOR_PEAK_TORQUE_NM
    if not (0 < args.torque_limit <= rn.MAX_TORQUE_NM):  # the bound a controller's limit has
        raise UserError(f"--torque-limit must be > 0 Nm and <= {rn.MAX_TORQUE_NM:g} Nm, got {args.torque_limit:g}")
    check_rt_priority(args.rt_priority)


def _control_law(args, adapt, rn):
    """What computes the command: the open-loop setpoint, the controller of --ctl, or that
    controller adapted (--adapt)."""
    if args.open_loop:
        return rn.OpenLoop(args.torque_limit, 1e-3)
    from rdht.control.controller import TorqueController

    law = rn.ClosedLoop(TorqueController.load(args.ctl))  # the file checked, also when adapted
    if adapt is None:
        return law
    from rdht.run.adaptation import AdaptiveLaw

    return AdaptiveLaw(args.ctl, adapt, log_path=args.log, delay_includes_link=True)


def _link(args, io, device, law, rn):
    """The device the run talks to: UDP, or the twin in real time (its file, hose and scenario)."""
    if io.kind == "udp":
        return rn.UdpLink(io.host, io.port, device=device)
    from rdht.twin.live import LiveTwin

    # twin:HOSE_CM replaces the twin file's hose length; plain "twin" keeps it
    hose_cm = io.hose_cm if args.io.partition(":")[2] else None
    params = twin_params(args, hose_cm, "--io twin:HOSE_CM")
    if args.scenario is not None:
        from dataclasses import replace

        from rdht.twin.scenarios import ScenarioTwin, resolve

        # the scenario's events act on this twin (--io, --twin): its hose is the twin's
        sc = resolve(args.scenario)
        sc = replace(sc, base=params, hose_cm=params.transmission.hose_length_m * 100.0)
        link = ScenarioTwin(sc, seed=args.seed)
    else:
        link = LiveTwin(params, seed=args.seed)
    if abs(link.dt - law.dt) > 1e-12:
        raise UserError(f"the controller runs at {law.dt:g} s, the twin at {link.dt:g} s")
    return link


def _report(args, stats: dict) -> int:
    from rdht.run.stats import format_summary

    error = stats["stop"].pop("error", None)
    for line in format_summary(stats):
        print(line)
    if args.log and stats["log"] is not None:
        print(f"  log: {args.log} ({stats['counts']['samples']} rows)")
    if "adaptation" in stats:
        print(_adapt_line(stats["adaptation"]))
    for message in stats["stop"].get("output_errors", []):
        print(f"rdht run: error: could not write {message}", file=sys.stderr)
    if error is not None:
        print("rdht run: error during the run (safe output sent, log written):", file=sys.stderr)
        traceback.print_exception(type(error), error, error.__traceback__, file=sys.stderr)
    return stats["stop"]["exit_code"]


def _adapt_settings(args, io):
    """The adaptation's settings from --adapt, --adapt-window, --adapt-dither (None without
    --adapt), and the checks of --scenario; UserError in one sentence."""
    if args.scenario is not None and io.kind != "twin":
        raise UserError(f"--scenario applies to --io twin only (the twin's parameters follow it), got --io {io}")
    if not args.adapt:
        if args.adapt_window is not None or args.adapt_dither is not None:
            raise UserError("--adapt-window and --adapt-dither apply with --adapt only")
        return None
    if args.open_loop:
        raise UserError("--adapt needs a controller file to adapt, not --open-loop")
    from rdht.run.adaptation import check_adapt_args

    window = 2.0 if args.adapt_window is None else args.adapt_window
    dither = 0.0 if args.adapt_dither is None else args.adapt_dither
    return check_adapt_args(window, dither)


def _adapt_line(a: dict) -> str:
    fe = a.get("final_estimate") or {}
    est = (
        f"final estimate {fe['freq_hz']:.2f} Hz, zeta {fe['zeta']:.3f}, {fe['delay_ms_sampled']:.2f} ms "
        f"({'with' if fe['delay_includes_link'] else 'without'} the one-tick link)"
        if fe.get("freq_hz") is not None
        else "no estimate"
    )
    return (
        f"  adaptation: {a.get('updates', 0)} updates, {a.get('fallbacks', 0)} fallbacks, "
        f"{a.get('rejected', 0)} rejected, {a.get('starved', 0)} without enough excitation; {est}; "
        f"status: {a.get('status')}"
    )


def add_arguments(p) -> None:
    """Register the flags of ``rdht run`` on its parser ``p``."""
    p.add_argument("ctl", nargs="?", default=None, help="controller file ctl.json (not with --open-loop)")
    p.add_argument(
        "--io",
        required=True,
        help="udp:HOST:PORT (the runner binds it; port 0: any free port) "
        "or twin[:HOSE_CM] (the twin in real time, 10-2000 cm, default: the --twin file's, 150)",
    )
    p.add_argument(
        "--setpoint",
        required=True,
        help="step:AMPL[@T0], sine:FREQ_HZ:AMPL[:BIAS], chirp:F0:F1:AMPL[:BIAS] or file:PATH.csv (Nm, s, Hz)",
    )
    add_number(p, "--duration", default=None, help="s (default: a file setpoint's length)")
    p.add_argument("--open-loop", action="store_true", help="send the setpoint as the motor command (identification)")
    p.add_argument("--log", default=None, help="CSV log: t, seq, setpoint, T_p, T_o, command, fault, latency_us")
    p.add_argument("--stats-json", default=None, help="write the statistics as JSON")
    _add_safety_arguments(p)
    p.add_argument(
        "--seed",
        type=non_negative_int("--seed"),
        default=0,
        help="twin: seed of the sensor errors and noise (default 0)",
    )
    add_twin_argument(p)
    _add_adapt_arguments(p)
    p.set_defaults(func=_cmd_run)


def _add_safety_arguments(p) -> None:
    """The flags that stop a run: the watchdog, the device's address, the connection timeout,
    the saturation time, the open-loop torque limit and the real-time priority."""
    add_number(p, "--watchdog-ms", default=20.0, help="stop when no measurement arrives for this long, ms (default 20)")
    p.add_argument(
        "--device",
        default=None,
        help="udp: HOST:PORT the device's measurements come from; datagrams from any other address are "
        "counted and ignored (default: the first address a measurement comes from)",
    )
    add_number(
        p,
        "--connect-timeout",
        default=10.0,
        help="udp: stop when the device's first measurement has not arrived after this long, s (default 10)",
    )
    add_number(
        p,
        "--max-saturation-ms",
        default=50.0,
        help="closed loop: stop when the command has been at the torque limit for this long in all, ms; "
        "a stretch as long within the limit starts the count again (default 50)",
    )
    add_number(
        p,
        "--torque-limit",
        default=None,
        help=f"open loop only: command limit, Nm (default {MOTOR_PEAK_TORQUE_NM:g}, the motor's peak)",
    )
    p.add_argument(
        "--rt-priority",
        type=int,
        default=50,
        help="SCHED_FIFO priority to ask for, 1-99 (default 50; 0: no SCHED_FIFO, no mlockall)",
    )


def _add_adapt_arguments(p) -> None:
    """The adaptive predictor's flags and the twin's scenario."""
    p.add_argument(
        "--adapt",
        action="store_true",
        help="adaptive predictor: estimate the plant beside the loop and install certified designs "
        "(same target) bumplessly; needs a controller designed from a plant and a target",
    )
    add_number(p, "--adapt-window", default=None, help="with --adapt: estimation window, s (0.48-60, default 2)")
    add_number(
        p,
        "--adapt-dither",
        default=None,
        help="with --adapt: RMS of a 2-80 Hz multisine added to the setpoint, Nm (0-2, default 0)",
    )
    p.add_argument(
        "--scenario",
        default=None,
        help="with --io twin: the twin's parameters follow a scenario: posture, warmup, delay-step, "
        "steady, or a scenario file (.json)",
    )
