"""Does a change of the twin's compiled kernel change what the twin computes? Every logged channel
of a few seconds of open- and closed-loop runs (hoses 0.5-3 m, pinned and unpinned tips, with and
without sensor noise, three amplitudes) from this tree against the same runs from the package at
a git revision, beside the revision's own runs with every command moved by one ulp: a
configuration whose runs a one-ulp change already moves (the tip slack, the lines unloading to
zero pressure, a loop near its stability limit) cannot tell rounding from a change, and is shown
apart. On the others, a kernel that only reassociates arithmetic stays within the one-ulp
perturbation's own difference. Beside it, the exact check: each run's logged channels hashed
(sha256) and compared bit for bit, also for the per-tick paths (software in the loop: a controller
outside the compiled loop, stepped per tick; LiveTwin), and for every twin file given with
``--twin`` (the same runs on that file's bench at each hose length).

    python studies/twin_kernel_equivalence.py [--base main] [--seconds 3] [--twin twin.json ...]
"""

from __future__ import annotations

import argparse
import hashlib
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
from rdht.twin.live import LiveTwin
from rdht.twin.twinfile import load

out_path, seconds, eps, twin = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
base_params = load(twin) if twin else None


class Outside:
    # a controller outside the compiled loop (software in the loop): the kernel's own, stepped
    # per tick from Python, so Bench.run takes its per-tick path
    def __init__(self, ctl):
        self.ctl, self.dt = ctl, ctl.dt

    def copy(self):
        return Outside(self.ctl.copy())

    def prime(self, command):
        self.ctl.prime(command)

    def step(self, setpoint, measurement):
        return self.ctl.step(setpoint, measurement)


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
        params = base_params.with_hose(hose) if base_params else None
        bench = Bench(params, seed=3, noise=noise) if params else Bench.with_hose(hose, seed=3, noise=noise)
        for name, make in conditions.items():
            cond = make(bench)
            for amp, bias in ((0.5, 0.0), (4.0, 1.0), (15.0, 0.0)):
                u = chirp(0.0, 100.0, seconds, amp, bias=bias).value * (1.0 + eps)
                sp = u * (0.5 if amp < 10 else 1.0)
                runs = {"open": bench.run(cond, commands=u, settle_s=0.2).channels,
                        "closed": bench.run(cond, controller=ctl, setpoint=sp, settle_s=0.2).channels}
                if amp == 4.0:  # the per-tick paths on one amplitude (they run in Python per tick)
                    runs["outside"] = bench.run(cond, controller=Outside(ctl), setpoint=sp, settle_s=0.2).channels
                    live = LiveTwin(bench.params, cond, seed=3, noise=noise, settle_s=0.2)
                    ticks = [(live.tick(float(c)), live.channels)[1] for c in u]
                    runs["live"] = {c: np.array([t[c] for t in ticks]) for c in ticks[0]}
                for loop, channels in runs.items():
                    for ch, v in channels.items():
                        out[f"{loop} {hose} m, noise {noise}, {name}, {amp} Nm/{ch}"] = v
np.savez(out_path, **out)
"""


def _runs(pythonpath: Path, out: Path, seconds: float, eps: float, twin: str = "") -> dict:
    """The child's runs with the package under ``pythonpath`` on the twin file ``twin`` (empty:
    the embedded default), as {configuration/channel: array}."""
    env = dict(os.environ, PYTHONPATH=str(pythonpath))
    subprocess.run([sys.executable, "-c", CHILD, str(out), str(seconds), str(eps), twin], env=env, check=True)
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


def _digest(runs: dict) -> str:
    """sha256 over every run's logged channels, in a fixed order."""
    h = hashlib.sha256()
    for key in sorted(runs):
        h.update(key.encode())
        h.update(np.ascontiguousarray(runs[key], dtype=float).tobytes())
    return h.hexdigest()


def _exact(name: str, base: dict, new: dict) -> None:
    """Print whether ``new`` reproduces ``base`` bit for bit, else where it differs most."""
    hb, hn = _digest(base), _digest(new)
    if hb == hn:
        print(f"{name}: bit-identical, {len(base)} logged channels (sha256 {hn[:16]})")
        return
    differ = [k for k in base if not np.array_equal(base[k], new[k])]
    cfgs = sorted({k.rsplit("/", 1)[0] for k in differ})
    rel = _worst(base, new)
    worst = max(cfgs, key=lambda c: rel[c])
    print(
        f"{name}: NOT bit-identical: {len(cfgs)} of {len(rel)} configurations differ, largest relative"
        f" difference {rel[worst]:.2e} ({worst})"
    )


def main() -> None:
    """Run both packages' configurations and print how far this tree's are from the revision's."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="main", help="git revision to compare against (default main)")
    ap.add_argument("--seconds", type=float, default=3.0, help="length of each run, s (default 3)")
    ap.add_argument(
        "--twin", action="append", default=[], help="a twin file whose runs are checked bit for bit too (repeatable)"
    )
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
        files = {}
        for i, path in enumerate(args.twin):
            twin = str(Path(path).resolve())
            files[path] = (
                _runs(tmp / "base" / "src", tmp / f"base{i}.npz", args.seconds, 0.0, twin),
                _runs(ROOT / "src", tmp / f"new{i}.npz", args.seconds, 0.0, twin),
            )
    _exact("the embedded default twin", base, new)
    for path, (b, n) in files.items():
        _exact(f"twin file {path}", b, n)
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
