"""The twin's compiled kernel alone, this tree's against a git revision's, in one process: a
closed-loop chirp at 1.5 m of hose with the sensors' noise drawn in the loop
(``physics.run_drawing`` on prepared arrays, as bench_twin's child times it), for the embedded
default twin and for each twin file, the revision's kernel and this tree's interleaved round by
round (the order rotated, so no case always runs first), each round's CPU time (thread_time)
divided by the revision's default kernel's in the same round. The host's speed varies by the
hour; a ratio in one round does not. The revision's ``physics.py`` is loaded beside this tree's
(the rest of the package is this tree's, so it must still fit this tree's parameters), and every
log is also compared with the revision's bit for bit.

    python benchmarks/bench_twin_kernel.py [--base main] [--twin studies/elastic_wall_twin.json ...]
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from _load import Row, cpu_load, print_rows

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ELASTIC_TWIN = os.path.join(ROOT, "studies", "elastic_wall_twin.json")


def _base_physics(rev: str, folder: str):
    """The revision ``rev``'s ``rdht.twin.physics``, imported as ``rdht.twin._physics_base``."""
    src = subprocess.run(
        ["git", "-C", ROOT, "show", f"{rev}:src/rdht/twin/physics.py"], capture_output=True, text=True, check=True
    ).stdout
    path = os.path.join(folder, "physics_base.py")
    with open(path, "w") as f:
        f.write(src)
    spec = importlib.util.spec_from_file_location("rdht.twin._physics_base", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def closed_loop_inputs(seconds: float) -> dict:
    """The run inputs every kernel case shares: a 0-100 Hz chirp setpoint of ``seconds`` (0.5 Nm),
    the tip's reference at rest, the paper's controller (25 Hz, zeta 0.707) and the log's channel
    count."""
    from rdht.control.controller import TorqueController
    from rdht.ident.excitation import chirp
    from rdht.model.plant import PlantModel
    from rdht.twin import physics

    ctl = TorqueController.design(PlantModel(freq_hz=32.77, zeta=0.0889, delay_s=3.09e-3), 25.0, math.sqrt(0.5))
    sp = chirp(0.0, 100.0, seconds, 0.5).value
    return {"sp": sp, "ref": np.zeros(sp.size + 1), "ctl": ctl, "n": physics.N_CHANNELS}


def kernel_cpu_s(mod, p, noise_std, inputs: dict, log) -> float:
    """CPU seconds of one closed-loop run of the kernel ``mod.run_drawing`` on the packed
    parameters ``p``, from rest, the noise drawn in the loop, into ``log``."""
    sp, ref, ctl = inputs["sp"], inputs["ref"], inputs["ctl"]
    x, ring = mod.initial_state(p)
    state = ctl.state.copy()
    t0 = time.thread_time()
    mod.run_drawing(p, x, ring, 0, sp, sp, ref, np.random.default_rng(1), noise_std, True, state, log)
    return time.thread_time() - t0


def _cases(base, twins: list[str], seconds: float) -> tuple[dict, dict]:
    """Every (twin, kernel) case's prepared arguments, and the shared run inputs."""
    from rdht.twin import Bench, clamped, paper_bench, physics
    from rdht.twin.twinfile import load

    cases = {}
    for twin in ["", *twins]:
        params = load(twin).with_hose(1.5) if twin else paper_bench(1.5)
        name = os.path.basename(twin) if twin else "default"
        noise_std = Bench(params, seed=0)._noise_std()
        cond = clamped(params)
        for tag, mod in (("base", base), ("tree", physics)):
            p = mod.pack(params, cond.mass_kg, cond.damping_n_s_m, cond.stiffness_n_m)
            cases[(name, tag)] = (mod, p, noise_std)
    return cases, closed_loop_inputs(seconds)


def _rounds(cases: dict, inputs: dict, rounds: int) -> tuple[dict, dict]:
    """Per case, each round's CPU time over the base default's in the same round; and each
    case's last log."""
    keys = list(cases)
    times = {k: [] for k in keys}
    logs = {}
    for r in range(rounds + 1):
        for key in keys[r % len(keys) :] + keys[: r % len(keys)]:
            mod, p, noise_std = cases[key]
            log = np.zeros((inputs["n"], inputs["sp"].size)).T
            log[:] = 0.0  # first touch outside the timing
            cpu_s = kernel_cpu_s(mod, p, noise_std, inputs, log)
            if r > 0:  # the first round compiles and loads
                times[key].append(cpu_s)
            logs[key] = log
    base = np.array(times[("default", "base")])
    return {k: np.array(v) / base for k, v in times.items()}, logs


def main(n_load: int = 2, base: str = "main", twins: tuple[str, ...] = (ELASTIC_TWIN,), rounds: int = 21) -> list[Row]:
    """The kernel's CPU-time ratios to the revision ``base``'s default twin, idle and loaded,
    for the default twin and each twin file in ``twins``."""
    with tempfile.TemporaryDirectory() as folder:
        cases, inputs = _cases(_base_physics(base, folder), list(twins), 20.0)
        idle, logs = _rounds(cases, inputs, rounds)
        with cpu_load(n_load):
            loaded, _ = _rounds(cases, inputs, rounds)
    rows = []
    for name, tag in cases:
        same = np.array_equal(logs[(name, "base")], logs[(name, tag)])
        label = f"{name}, {'this tree' if tag == 'tree' else base}: kernel CPU / {base}'s default kernel"
        if tag == "tree":
            label += " (logs bit-identical)" if same else " (logs DIFFER from the revision's)"
        rows.append(Row(label, "x", idle[(name, tag)], loaded[(name, tag)]))
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="main", help="git revision whose kernel is the baseline (default main)")
    ap.add_argument("--twin", action="append", help="a twin file (repeatable; default studies/elastic_wall_twin.json)")
    args = ap.parse_args()
    files = tuple(os.path.abspath(t) for t in args.twin) if args.twin else (ELASTIC_TWIN,)
    print_rows("digital twin's compiled kernel (20 s closed-loop chirp, 1.5 m)", main(base=args.base, twins=files))
