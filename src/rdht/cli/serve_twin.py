"""``rdht serve-twin``: the digital twin as a bench device on UDP (for dry runs and tests)."""

from __future__ import annotations

import json
import socket
import sys

from rdht.cli.common import (
    UserError,
    add_number,
    add_twin_with_hose,
    check_hose_cm,
    check_out_path,
    check_positive,
    check_rt_priority,
    non_negative_int,
    twin_params,
)

#: ``rdht serve-twin`` in ``rdht --help``
HELP = "play the twin as a bench device speaking the rdht run protocol"


def _cmd_serve_twin(args) -> int:
    from rdht.run.protocol import SEQ_MODULUS
    from rdht.run.serve_twin import Emulator, write_record
    from rdht.twin.live import LiveTwin

    if not 1 <= args.port <= 65535:
        raise UserError(f"--port must lie in 1-65535, got {args.port}")
    if args.hose_cm is not None:
        check_positive(args.hose_cm, "--hose-cm")
        check_hose_cm(args.hose_cm, "--hose-cm")
    if not (0 <= args.drop < 1):
        raise UserError(f"--drop must be a probability in [0, 1), got {args.drop:g}")
    if args.duration is not None:
        check_positive(args.duration, "--duration", "s")
    check_rt_priority(args.rt_priority)
    if args.progress_every < 0:
        raise UserError(f"--progress-every must be >= 0 ticks, got {args.progress_every}")
    check_positive(args.command_window_ms, "--command-window-ms")
    if args.record_last:
        check_out_path(args.record_last, (".json",), "--record-last")
    params = twin_params(args, args.hose_cm)
    twin = LiveTwin(params, seed=args.seed)
    max_ms = (SEQ_MODULUS // 2 - 1) * twin.dt * 1e3  # the device-side rule counts the window in seqs
    if args.command_window_ms > max_ms:
        raise UserError(f"--command-window-ms must be at most {max_ms:g} ms, got {args.command_window_ms:g}")
    try:
        emu = Emulator(
            args.host, args.port, twin, drop=args.drop, seed=args.seed, command_window_s=args.command_window_ms * 1e-3
        )
    except socket.gaierror as exc:
        raise UserError(f"--host {args.host} does not resolve ({exc.strerror})") from None
    print(
        f"rdht serve-twin: sending measurements to udp:{args.host}:{args.port} every {twin.dt * 1e3:g} ms "
        f"from udp:{emu.address[0]}:{emu.address[1]} (hose {params.transmission.hose_length_m * 100.0:g} cm, "
        f"drop {args.drop:g}, command window {args.command_window_ms:g} ms)",
        file=sys.stderr,
        flush=True,
    )
    rec = emu.serve(args.duration, rt_priority=args.rt_priority, progress_every=args.progress_every)
    if args.record_last:
        write_record(args.record_last, rec)
    print(
        json.dumps(
            {"last_command": rec["last_command"], "ticks": rec["ticks"], "commands_received": rec["commands_received"]}
        )
    )
    return 0


def add_arguments(p) -> None:
    """Register the flags of ``rdht serve-twin`` on its parser ``p``."""
    from rdht.run.protocol import COMMAND_WINDOW_S

    p.add_argument("--port", type=int, required=True, help="UDP port the runner listens on")
    p.add_argument("--host", default="127.0.0.1", help="host the runner listens on (default 127.0.0.1)")
    add_twin_with_hose(p)
    add_number(p, "--drop", default=0.0, help="probability of dropping each datagram, both directions (default 0)")
    p.add_argument(
        "--seed",
        type=non_negative_int("--seed"),
        default=0,
        help="seed of the drops and of the twin's sensors (default 0)",
    )
    add_number(
        p, "--duration", default=None, help="stop after this many s of ticks (default: run until SIGINT/SIGTERM)"
    )
    p.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        help="SCHED_FIFO priority to ask for, 1-99 (default 0: none; a precise device clock for benchmarks)",
    )
    p.add_argument(
        "--progress-every",
        type=int,
        default=0,
        help="print 'tick N' on stdout every N ticks (default 0: never), for scripts to follow",
    )
    add_number(
        p,
        "--command-window-ms",
        default=COMMAND_WINDOW_S * 1e3,
        help="apply a command only for a measurement sent within this window, ms "
        f"(default {COMMAND_WINDOW_S * 1e3:g}; the protocol's device-side rule)",
    )
    p.add_argument(
        "--record-last", default=None, help="write what was received (last command, counts) to this JSON file at exit"
    )
    p.set_defaults(func=_cmd_serve_twin)
