"""Command line: ``rdht tune``, ``rdht reproduce`` and the other subcommands, one module each.

Hz and ms at this edge, SI inside. A user error prints one line ``rdht: error: ...`` and exits
with code 2; nothing is written. User errors are recognised by type: the CLI's own
:class:`~rdht.cli.common.UserError`, the library's :class:`rdht._validate.InputError` (bad
parameters and files) and ``OSError`` (a file that cannot be read or written, shown with its
path). Anything else is a bug and keeps its traceback. Ctrl-C, SIGTERM and SIGHUP print one
line and exit with 128 + the signal number.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys

from rdht._validate import InputError
from rdht.cli.common import Parser, UserError

__all__ = ["SUBCOMMANDS", "build_parser", "main", "os_error_message", "version"]

# the subcommand modules, in the order of ``rdht --help``; each has HELP (its line there),
# DESCRIPTION where its --help opens with one, and add_arguments(parser)
SUBCOMMANDS = (
    "reproduce",
    "tune",
    "demo",
    "identify",
    "chirp",
    "bench",
    "export",
    "run",
    "serve-twin",
    "robust",
    "twin",
    "studio",
    "hri",
)


def version() -> str:
    """The version of the code that runs (``rdht.__version__``), not the metadata of whatever rdht
    pip installed."""
    from rdht._version import __version__

    return __version__


def build_parser() -> Parser:
    """The ``rdht`` argument parser with every subcommand registered: a parser per module of
    :data:`SUBCOMMANDS`, with its ``HELP`` and ``DESCRIPTION``, given its flags by its
    ``add_arguments``."""
    import importlib

    parser = Parser(prog="rdht", description="Torque control of rolling-diaphragm hydrostatic transmissions")
    parser.add_argument("--version", action="version", version=f"rdht {version()}")
    sub = parser.add_subparsers(dest="command", parser_class=Parser)
    for name in SUBCOMMANDS:
        command = importlib.import_module(f"rdht.cli.{name.replace('-', '_')}")
        p = sub.add_parser(name, help=command.HELP, description=getattr(command, "DESCRIPTION", None))
        command.add_arguments(p)
    return parser


def os_error_message(exc: OSError) -> str:
    """'<path>: <reason>' from an OSError (its errno text and file name), not its first arg."""
    reason = exc.strerror or (str(exc.args[0]) if exc.args else type(exc).__name__)
    names = [n for n in (exc.filename, exc.filename2) if n is not None]
    if not names:
        return str(exc) if exc.strerror is None else reason
    return f"{' -> '.join(os.fsdecode(n) for n in names)}: {reason}"


def _ignore_unraisable(unraisable) -> None:
    """sys.unraisablehook after an interruption: the process is about to exit with its one line."""


def main(argv: list[str] | None = None) -> int:
    """Run ``rdht`` with ``argv`` (default: the process's arguments); the exit code.

    User errors print one line and return 2; an interruption returns 128 + the signal number.
    """
    if (sys.argv[1:] if argv is None else list(argv)) == ["--version"]:  # without importing every subcommand
        print(f"rdht {version()}")
        return 0
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help, --version
            return int(exc.code or 0)
        if getattr(args, "func", None) is None:
            parser.print_help()
            return 2
        return int(args.func(args) or 0)
    except BrokenPipeError:  # output piped into e.g. head: not an error of the user's
        # the rest of the output goes nowhere; the file lives as long as the process
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115
        return 0
    except (UserError, InputError) as exc:
        print(f"rdht: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"rdht: error: {os_error_message(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM/SIGHUP turned into rdht._files.Interrupted
        signum = getattr(exc, "signum", signal.SIGINT)
        # an interruption can leave a third-party object half-built (numba's compiler stopped
        # inside an LLVM pass): its __del__ then fails at exit with an "Exception ignored"
        # report that would follow the one line below; what was ours is already cleaned up
        sys.unraisablehook = _ignore_unraisable
        print(f"rdht: interrupted ({signal.Signals(signum).name}); nothing half-written was left", file=sys.stderr)
        return 128 + int(signum)
