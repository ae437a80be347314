"""Does a change of the twin's compiled kernel change what the twin computes? Every logged channel
of a few seconds of open- and closed-loop runs (hoses 0.5-3 m, pinned and unpinned tips, with and
without sensor noise, three amplitudes) from this tree against the same runs from the package at
a git revision, beside the revision's own runs with every command moved by one ulp: a
configuration whose runs a one-ulp change already moves (the tip slack, the lines unloading to
zero pressure, a loop near its stability limit) cannot tell rounding from a change, and is shown
apart. On the others, a kernel that only reassociates arithmetic stays within the one-ulp
perturbation's own difference.

    python studies/twin_kernel_equivalence.py [--base main] [--seconds 3]
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# the runs, in a child process that imports whichever package PYTHONPATH names
CHILD = r"""
import math, sys
import numpy as np
from rdht.control.controller import TorqueController
from rdht.ident.excitation import chirp
from rdht.model.plant import PlantModel
from rdht.twin import Bench, clamped, free_link, hand, imposed_motion

out_path, seconds, eps = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
table1 = {1.0: (40.86, 0.0994, 3.10e-3), 1.5: (32.02, 0.0831, 3.75e-3), 2.0: (28.35, 0.0898, 3.94e-3)}
# the closed loops: the paper's design on its own hose, a slower one beyond Table I's lengths
designs = {0.5: (1.0, 10.0), 1.0: (1.0, 25.0), 1.5: (1.5, 25.0), 2.0: (2.0, 25.0), 3.0: (2.0, 10.0)}
conditions = {"clamped": lambda b: clamped(b.params), "free": lambda b: free_link(),
              "hand": lambda b: hand(1, b.params), "imposed": lambda b: imposed_motion(10.0, 1.0)}
out = {}
for hose, (plant_of, wt) in designs.items():
    f, z, d = table1[plant_of]
    ctl = TorqueController.design(PlantModel(freq_hz=f, zeta=z, delay_s=d), wt, math.sqrt(0.5))
    for noise in (True, False):
        bench = Bench.with_hose(hose, seed=3, noise=noise)
        for name, make in conditions.items():
            cond = make(bench)
            for amp, bias in ((0.5, 0.0), (4.0, 1.0), (15.0, 0.0)):
                u = chirp(0.0, 100.0, seconds, amp, bias=bias).value * (1.0 + eps)
                runs = {"open": bench.run(cond, commands=u, settle_s=0.2),
                        "closed": bench.run(cond, controller=ctl, setpoint=u * (0.5 if amp < 10 else 1.0), settle_s=0.2)}
                for loop, log in runs.items():
                    for ch, v in log.channels.items():
                        out[f"{loop} {hose} m, noise {noise}, {name}, {amp} Nm/{ch}"] = v
np.savez(out_path, **out)
"""


def _runs(pythonpath: Path, out: Path, seconds: float, eps: float) -> dict:
    """The child's runs with the package under ``pythonpath``, as {configuration/channel: array}."""
    env = dict(os.environ, PYTHONPATH=str(pythonpath))
    subprocess.run([sys.executable, "-c", CHILD, str(out), str(seconds), str(eps)], env=env, check=True)
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


def _worst(a: dict, b: dict) -> dict:
    """Per configuration: the largest max|b - a| / max|a| over its channels."""
    rel = {}
    for key, x in a.items():
        cfg = key.rsplit("/", 1)[0]
        d = float(np.max(np.abs(b[key] - x)) / max(float(np.max(np.abs(x))), 1e-300))
        rel[cfg] = max(rel.get(cfg, 0.0), d)
    return rel


def main() -> None:
    """Run both packages' configurations and print how far this tree's are from the revision's."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="main", help="git revision to compare against (default main)")
    ap.add_argument("--seconds", type=float, default=3.0, help="length of each run, s (default 3)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        tar = subprocess.run(
            ["git", "-C", str(ROOT), "archive", args.base, "src/rdht"], capture_output=True, check=True
        )
        with tarfile.open(fileobj=io.BytesIO(tar.stdout)) as archive:
            archive.extractall(tmp / "base", filter="data")
        base = _runs(tmp / "base" / "src", tmp / "base.npz", args.seconds, 0.0)
        ulp = _runs(tmp / "base" / "src", tmp / "ulp.npz", args.seconds, float(np.finfo(float).eps))
        new = _runs(ROOT / "src", tmp / "new.npz", args.seconds, 0.0)
    own, change = _worst(base, ulp), _worst(base, new)
    calm = [c for c in own if own[c] < 1e-9]
    print(f"{len(calm)} of {len(own)} configurations move by < 1e-9 under a one-ulp change of the commands")
    print(f"  on them, this tree against {args.base}: largest relative difference {max(change[c] for c in calm):.2e}")
    print(f"  (the one-ulp perturbation's own: {max(own[c] for c in calm):.2e})")
    for c in sorted(calm, key=lambda c: -change[c])[:5]:
        print(f"    {c:44s} {change[c]:.2e}   one ulp: {own[c]:.2e}")
    per_channel = {}
    for key, x in base.items():
        cfg, ch = key.rsplit("/", 1)
        if cfg in calm:
            d = float(np.max(np.abs(new[key] - x)))
            if d >= per_channel.get(ch, (-1.0,))[0]:
                per_channel[ch] = (d, float(np.max(np.abs(x))), cfg)
    for ch, (d, scale, cfg) in sorted(per_channel.items()):
        note = "bit-identical everywhere" if d == 0.0 else f"max {d:.3e} of {scale:.3e} in {cfg}"
        print(f"  {ch:9s} {note}")
    moved = [c for c in own if c not in calm]
    if moved:
        print(
            f"{len(moved)} configurations a one-ulp change moves visibly (relative {min(own[c] for c in moved):.1e}"
            f" to {max(own[c] for c in moved):.1e}); this tree's differ by {min(change[c] for c in moved):.1e}"
            f" to {max(change[c] for c in moved):.1e}: not comparable sample by sample"
        )


if __name__ == "__main__":
    main()
