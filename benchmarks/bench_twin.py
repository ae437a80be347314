"""Speed of the twin: a 100 s closed-loop chirp at 1 kHz (controller included), compiled,
against the same loop run as pure Python (numba disabled, in a subprocess, on a shorter
record and scaled per tick), in the same run, idle and with two busy background processes.
Target: >= 3000x faster than real time on one core (the idle run; the loaded run shares the
core with busy processes and is shown beside it), so a calibration's many runs stay short.
Where a tick's CPU time goes is shown beside it: the compiled loop alone on prepared arrays
(``physics.run_drawing`` as Bench.run calls it, with the noise drawn; then ``physics.run``
without noise, with the controller kernel and open loop). Since the host's speed varies by the
hour, the same child measures machine references on code that never changes (a pure-Python sum,
a fixed compiled chain of multiply-adds and a fixed compiled loop of periodic branches; the
host's slow spells slow the sum and the branchy loop as they slow the twin, not the chain:
``bench_twin_spells``); the target stays absolute. Compile time is measured separately: a fresh
process with an empty numba cache (compile) and one with the cache filled (load). The twin is the
embedded default at 1.5 m of hose, or a twin file's (``--twin``, at the same hose length).

    python benchmarks/bench_twin.py [--twin twin.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
from _load import Row, cpu_load, print_rows

# the fixed compiled chain of dependent multiply-adds the host's speed is also read by (here
# and in bench_twin_spells): code that never changes
CHAIN = r"""
from numba import njit
@njit(cache=False)
def _chain(n):
    a, b = 0.5, 0.25
    for _ in range(n):
        a = a * 0.999 + b
        b = b * 0.998 - a * 1e-3
    return a + b
"""


def _branchy_source(n_branches: int = 120) -> str:
    """A fixed compiled reference of many distinct branches, each taken on a short fixed period
    of the loop's counter (so a trained predictor foresees every one): branchy code, like
    CPython's and the twin's, is what the host's slow spells slow; they leave the dependent
    chain as it is (``bench_twin_spells``)."""
    body = []
    for j in range(n_branches):
        k = 2 + (5 * j) % 6
        a, b = j % 8, (j + 3) % 8
        body.append(
            f"        if i % {k} == {(3 * j) % k}:\n            a{a} = a{a} * 0.999 + 0.25\n"
            f"        else:\n            a{b} = a{b} * 0.998 - 0.1"
        )
    return (
        "from numba import njit\n@njit(cache=False)\ndef _branchy(n):\n    a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = 0.5\n"
        "    for i in range(n):\n" + "\n".join(body) + "\n    return a0 + a1 + a2 + a3 + a4 + a5 + a6 + a7\n"
    )


BRANCHY = _branchy_source()

CHILD = (
    r"""
import json, math, sys, time
import numpy as np
t0 = time.perf_counter()
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel
from rdht.twin import Bench, clamped
from rdht.ident.excitation import chirp
import_s = time.perf_counter() - t0
seconds, twin = float(sys.argv[1]), sys.argv[3]
ctl = TorqueController.design(PlantModel(freq_hz=32.77, zeta=0.0889, delay_s=3.09e-3), 25.0, math.sqrt(0.5))
if twin:  # a twin file's bench, at the default's hose length
    from rdht.twin.twinfile import load
    bench = Bench(load(twin).with_hose(1.5), seed=0)
else:
    bench = Bench.with_hose(1.5, seed=0)
sp = chirp(0.0, 100.0, seconds, 0.5).value
t1 = time.perf_counter()
bench.run(clamped(bench.params), controller=ctl, setpoint=sp[:10], settle_s=0.0)
first_s = time.perf_counter() - t1
runs, cpu = [], []
for _ in range(int(sys.argv[2])):
    t2, c2 = time.perf_counter(), time.thread_time()
    bench.run(clamped(bench.params), controller=ctl, setpoint=sp, settle_s=0.0)
    runs.append(time.perf_counter() - t2)
    cpu.append(time.thread_time() - c2)
# where the time goes: the compiled loop alone on prepared arrays (no log allocation): with the
# noise drawn as Bench.run draws it, then without noise, closed loop (twin + controller kernel)
# and open loop (twin alone)
from rdht.twin import physics
cond = clamped(bench.params)
p = physics.pack(bench.params, cond.mass_kg, cond.damping_n_s_m, cond.stiffness_n_m)
n = sp.size
zeros3, ref, log = np.zeros((n, 3)), np.zeros(n + 1), np.zeros((physics.N_CHANNELS, n)).T
kernel_cpu = {"drawing": [], "closed": [], "open": []}
for _ in range(int(sys.argv[2])):
    for mode in kernel_cpu:
        x, ring = physics.initial_state(p)
        state = ctl.state.copy()
        c2 = time.thread_time()
        if mode == "drawing":  # closed loop with the sensors' noise drawn in the loop, as Bench.run
            physics.run_drawing(p, x, ring, 0, sp, sp, ref, np.random.default_rng(1), bench._noise_std(), True, state, log)
        else:
            physics.run(p, x, ring, 0, sp, sp, ref, zeros3, mode == "closed", state, log)
        kernel_cpu[mode].append(time.thread_time() - c2)
# the machine's speed in the same process, code that never changes: pure Python (the sum the
# host's speed is quoted by), a fixed compiled chain of dependent multiply-adds and a fixed
# compiled loop of periodic branches, so a reader sees whether a change in the factor is the code
# or the host (the host's slow spells slow the twin, the Python sum and the branchy loop together
# and leave the chain as it is: bench_twin_spells)
"""
    + CHAIN
    + BRANCHY
    + r"""
_chain(10); _branchy(10)
ref_py, ref_nb, ref_br = [], [], []
for _ in range(int(sys.argv[2])):
    c2 = time.thread_time(); sum(range(10**7)); ref_py.append(time.thread_time() - c2)
    c2 = time.thread_time(); _chain(10**7); ref_nb.append((time.thread_time() - c2) / 10**7)
    c2 = time.thread_time(); _branchy(10**6); ref_br.append((time.thread_time() - c2) / 10**6)
print(json.dumps({"ref_python_s": ref_py, "ref_chain_s": ref_nb, "ref_branchy_s": ref_br, "import_s": import_s, "first_call_s": first_s, "run_s": min(runs), "runs_s": runs, "cpu_s": cpu,
                  "kernel_drawing_cpu_s": kernel_cpu["drawing"], "kernel_closed_cpu_s": kernel_cpu["closed"],
                  "kernel_open_cpu_s": kernel_cpu["open"],
                  "seconds": seconds}))
"""
)


def child(seconds: float, env_extra: dict, repeat: int = 3, twin: str = "") -> dict:
    """Run the timing child in a fresh process with ``env_extra`` on the twin file ``twin`` (empty:
    the embedded default) and return what it measured."""
    env = dict(os.environ, **env_extra)
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(seconds), str(repeat), twin],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _measure(cache: str, repeat: int, twin: str = "") -> tuple[np.ndarray, ...]:
    """(compiled s per tick, pure-Python s per tick, compiled CPU s per tick, the CPU s per
    tick of the compiled loop alone, closed loop with the noise drawn, closed and open loop without
    noise, and the machine references: CPU s of a pure-Python ``sum(range(10**7))``, per step of
    a fixed compiled chain and per iteration of a fixed compiled branchy loop), over ``repeat``
    runs."""
    warm = child(100.0, {"NUMBA_CACHE_DIR": cache}, repeat, twin)
    py = child(0.5, {"NUMBA_DISABLE_JIT": "1"}, max(2, repeat // 2), twin)
    per_tick = warm["seconds"] * 1000
    return (
        np.array(warm["runs_s"]) / per_tick,
        np.array(py["runs_s"]) / (py["seconds"] * 1000),
        np.array(warm["cpu_s"]) / per_tick,
        np.array(warm["kernel_drawing_cpu_s"]) / per_tick,
        np.array(warm["kernel_closed_cpu_s"]) / per_tick,
        np.array(warm["kernel_open_cpu_s"]) / per_tick,
        np.array(warm["ref_python_s"]),
        np.array(warm["ref_chain_s"]),
        np.array(warm["ref_branchy_s"]),
    )


def main(repeat: int = 3, n_load: int = 2, twin: str = "") -> list[Row]:
    """The benchmark's rows: compiled and pure-Python speed, idle and loaded, and compile / load
    times, for the twin file ``twin`` (empty: the embedded default)."""
    with tempfile.TemporaryDirectory() as cache:
        cold_i = child(1.0, {"NUMBA_CACHE_DIR": cache}, 1, twin)
        cached_i = child(1.0, {"NUMBA_CACHE_DIR": cache}, 1, twin)
        c_i, p_i, u_i, kd_i, kc_i, ko_i, rp_i, rc_i, rb_i = _measure(cache, repeat, twin)
        with cpu_load(n_load):
            c_l, p_l, u_l, kd_l, kc_l, ko_l, rp_l, rc_l, rb_l = _measure(cache, repeat, twin)
            cached_l = child(1.0, {"NUMBA_CACHE_DIR": cache}, 1, twin)
    rt_i, rt_l = 1e-3 / c_i, 1e-3 / c_l
    # "on one core": the run's own CPU time (thread_time), which other processes on a shared
    # machine do not inflate; the wall-clock factor beside it
    speed = Row(
        "compiled twin + controller, real-time factor (CPU time)", "x", 1e-3 / u_i, 1e-3 / u_l, target=">= 3000x"
    )
    speed.ok = bool(np.median(1e-3 / u_i) >= 3000.0)
    return [
        speed,
        Row("compiled twin + controller, real-time factor (wall clock)", "x", rt_i, rt_l),
        Row("compiled, per 1 kHz tick", "ns", c_i, c_l, scale=1e9),
        # where a tick's CPU time goes: the compiled loop alone, with the noise drawn as in
        # Bench.run, then without noise, with and without the controller (the rest of Bench.run
        # is its set-up, its log arrays' first touch and its result record)
        Row("  of which the compiled loop with its noise draws (CPU)", "ns", kd_i, kd_l, scale=1e9),
        Row("  of which the compiled loop, twin + controller, no noise (CPU)", "ns", kc_i, kc_l, scale=1e9),
        Row("  of which the twin alone, open loop (CPU)", "ns", ko_i, ko_l, scale=1e9),
        # the host's speed, measured beside the factor on code that never changes
        Row("machine reference: pure-Python sum(range(10**7)) (CPU)", "s", rp_i, rp_l),
        Row("machine reference: fixed compiled chain, per multiply-add pair (CPU)", "ns", rc_i, rc_l, scale=1e9),
        Row("machine reference: fixed compiled branchy loop, per 120 branches (CPU)", "ns", rb_i, rb_l, scale=1e9),
        Row("baseline: same loop in pure Python, per tick", "us", p_i, p_l, scale=1e6),
        Row("pure Python / compiled (speed ratio)", "x", np.median(p_i) / c_i, np.median(p_l) / c_l),
        Row("numba compile, empty cache (first call)", "s", np.array([cold_i["first_call_s"]]), np.array([])),
        Row(
            "first call with the cache filled",
            "ms",
            np.array([cached_i["first_call_s"]]),
            np.array([cached_l["first_call_s"]]),
            scale=1e3,
        ),
    ]


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--twin", default="", help="a twin file to measure (default: the embedded twin)")
    args = ap.parse_args()
    if args.twin:  # a bad file is said here in one sentence, not as the child's traceback
        from rdht._validate import InputError
        from rdht.twin.twinfile import load

        try:
            load(args.twin)
        except InputError as exc:
            ap.error(str(exc))
    title = "digital twin: 100 s closed-loop chirp at 1 kHz"
    if args.twin:
        title += f" ({args.twin} at 1.5 m)"
    print_rows(title, main(twin=os.path.abspath(args.twin) if args.twin else ""))
