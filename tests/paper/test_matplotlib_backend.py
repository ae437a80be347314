"""Importing the report's modules, and drawing and saving a figure with them, leaves the user's
matplotlib backend alone and pyplot unimported (a fresh interpreter: this one has imported both
already).

In a module of its own so that xdist's ``--dist loadscope`` can run it beside the reproduce
run of ``test_reproduce.py`` instead of after it."""

import os
import subprocess
import sys


def test_import_leaves_the_matplotlib_backend_alone(tmp_path):
    # matplotlib is loaded by the first figure, not by the import: draw one, so that the check
    # covers what the figures do to the backend and not only what importing does
    code = (
        "import matplotlib, sys; matplotlib.use('svg'); import rdht.paper.reproduce, rdht.paper.plots as P; "
        "fig = P.new_figure((2, 2)); fig.subplots().plot([0, 1]); fig.tight_layout(); "
        f"P.save(fig, {str(tmp_path / 'x.png')!r}); "
        "print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env={**os.environ, "MPLBACKEND": ""}
    ).stdout.split()
    assert out == ["svg", "False"]
    assert (tmp_path / "x.png").stat().st_size > 0
