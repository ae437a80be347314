"""Importing the report's modules leaves the user's matplotlib backend alone and pyplot
unimported (a fresh interpreter: this one has imported both already).

In a module of its own so that xdist's ``--dist loadscope`` can run it beside the reproduce
run of ``test_reproduce.py`` instead of after it."""

import os
import subprocess
import sys


def test_import_leaves_the_matplotlib_backend_alone():
    code = (
        "import matplotlib, sys; matplotlib.use('svg'); import rdht.paper.reproduce, rdht.paper.plots; "
        "print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env={**os.environ, "MPLBACKEND": ""}
    ).stdout.split()
    assert out == ["svg", "False"]
