"""``rdht studio``: the interactive tuning page, served on 127.0.0.1 until Ctrl-C."""

from __future__ import annotations

import os
import sys

from rdht._validate import InputError
from rdht.cli.common import UserError

#: ``rdht studio`` in ``rdht --help``
HELP = "interactive tuning page in the browser (local only)"
#: what ``rdht studio --help`` says first
DESCRIPTION = (
    "Serve a local page on 127.0.0.1 to tune the controller interactively: the measured FRF "
    "and its fit, sliders for the target, structure, sample period and torque limit, live closed-loop "
    "Bode, steps, delay range, margins and the certified targets; Save writes ctl.json (as 'rdht tune "
    "--save'), Export a zip of the generated code, both inside the folder studio is started in."
)


def error_text(exc: BaseException) -> str | None:
    """The line the CLI prints for a user error (the page shows the same); None for a bug."""
    from rdht.cli import os_error_message

    if isinstance(exc, (UserError, InputError)):
        return f"rdht: error: {exc}"
    if isinstance(exc, OSError):
        return f"rdht: error: {os_error_message(exc)}"
    return None


def open_studio(source_path: str | None, port: int):
    """The server ``rdht studio SOURCE --port PORT`` runs, listening but not yet serving.

    ``source_path`` is loaded in the working folder (the folder files go into); a file it cannot
    read has its sentence printed to stderr and shown on the page, where another file can be
    opened. Separate from the serving loop so that the same server can be served in process.
    """
    from rdht.studio import server, session

    try:
        source = session.load_source(source_path)
    except (InputError, OSError) as exc:  # shown on the page too; another file can be opened there
        text = error_text(exc)
        print(text, file=sys.stderr, flush=True)
        source = session.Source(source_path, "none", None, None, error=text)
    try:
        return server.StudioServer(session.Studio(source), os.getcwd(), port, error_text=error_text)
    except OSError as exc:
        raise UserError(f"cannot listen on {server.HOST}:{port} ({exc.strerror or exc})") from None


def _cmd_studio(args) -> int:
    from rdht import _files
    from rdht.studio import server

    if not 0 <= args.port <= 65535:
        raise UserError(f"--port must lie in 0-65535 (0: any free port), got {args.port}")
    srv = open_studio(args.source, args.port)
    print(f"rdht studio: serving {srv.url} (files go into {srv.root}; Ctrl-C stops)", flush=True)
    if not args.no_browser:
        import threading
        import webbrowser

        # beside the server: a browser command that waits (a $BROWSER without '&') must not
        # hold the serving off, and Ctrl-C reaches the serving loop at any time
        threading.Thread(target=webbrowser.open, args=(srv.url,), daemon=True).start()
    try:
        with _files.signals_interrupt(("SIGTERM", "SIGHUP")):
            server.serve(srv)
    except KeyboardInterrupt:
        print("rdht studio: stopped", flush=True)
    return 0


def add_arguments(p) -> None:
    """Register the flags of ``rdht studio`` on its parser ``p``."""
    p.add_argument(
        "source",
        nargs="?",
        default=None,
        metavar="plant.json|log.csv|frf.csv",
        help="plant.json from 'rdht identify --save', a log (columns T_d, T_p) or an FRF file",
    )
    p.add_argument("--port", type=int, default=8765, help="TCP port on 127.0.0.1 (default 8765; 0: any free port)")
    p.add_argument("--no-browser", action="store_true", help="do not open the default browser")
    p.set_defaults(func=_cmd_studio)
