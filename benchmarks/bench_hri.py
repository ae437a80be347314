"""Cost of the coupled-stability analysis (``rdht hri``, ``rdht.control.interaction``), idle and
with two busy background processes:

- the region map, 40 x 40 arms at one inertia (target <= 2 s), beside a baseline in the same
  run: the sampled loop's stability checked 1600 times with the existing per-plant test
  (``rdht.control.analysis.is_stable``, the design loop), so the ratio says what a map costs in
  units of the simplest stability question rdht already answers;
- the twin check: 24 (stiffness, damping) arms on the twin (kicked runs) with the model's
  verdict per point and the onset bisections of four damping lines, smith (target <= 30 s);
- the sampled port's passivity scan (400 frequencies, 401 aliases each).

The check's agreement is printed too (verdicts outside +/-10 % of the onset; each onset, model /
twin), for both structures and the paper's printed gains, model and designs on Table I's 150 cm
plant: this is the full check that the test suite runs a smaller part of.

    python benchmarks/bench_hri.py
"""

from __future__ import annotations

import math

import numpy as np
from _load import Row, check, cpu_load, paired, print_rows, timings

from rdht import PlantModel, TorqueController
from rdht.control import analysis
from rdht.control import interaction as I
from rdht.paper.hri import CHECK_DAMPING, CHECK_INERTIA, CHECK_STIFFNESS, designs
from rdht.twin import Bench
from rdht.twin.hri import check_arms, output_side
from rdht.twin.human import ELBOW
from rdht.twin.params import paper_bench

PLANT = PlantModel(32.02, 0.0831, 0.00325)


def _setup():
    params = paper_bench(1.5)
    ctls = {
        s: TorqueController.design(
            PLANT, target_freq_hz=25.0, target_zeta=0.7071, dt=1e-3, torque_limit=19.6, structure=s
        )
        for s in TorqueController.structures
    }
    model = I.JointModel(PLANT, output_side(params))
    env = I.ArmEnvelope("elbow", **ELBOW)
    return params, ctls, model, env


def main(repeat: int = 5, n_load: int = 2) -> list[Row]:
    """The timings (idle and beside ``n_load`` busy processes, ``repeat`` runs each) and the
    twin check's agreement, as rows."""
    params, ctls, model, env = _setup()
    smith = ctls["smith"]

    def region():
        I.stable_region(model, smith, env, 40, 40, inertias_kgm2=[CHECK_INERTIA])

    def baseline():
        for _ in range(1600):
            analysis.is_stable(smith, PLANT)

    def twin_check():
        check_arms(Bench(params, seed=0, noise=False), smith, PLANT, CHECK_STIFFNESS, CHECK_DAMPING, CHECK_INERTIA)

    port = model.port(smith)

    def scan():
        I.passivity(port)

    def measure():
        r, b = paired(region, baseline, repeat)
        c = timings(twin_check, repeat=max(2, repeat // 2))
        p = timings(scan, repeat=repeat)
        return r, b, c, p

    r_i, b_i, c_i, p_i = measure()
    with cpu_load(n_load):
        r_l, b_l, c_l, p_l = measure()
    rows = [
        check(Row("region map 40 x 40 (one inertia)", "s", r_i, r_l, target="<= 2 s"), 2.0),
        Row("baseline: 1600 x analysis.is_stable (design loop)", "s", b_i, b_l),
        Row("region / baseline", "x", r_i / b_i, r_l / b_l),
        check(
            Row(
                f"twin check, {len(CHECK_STIFFNESS) * len(CHECK_DAMPING)} points + onsets (smith)",
                "s",
                c_i,
                c_l,
                target="<= 30 s",
            ),
            30.0,
        ),
        Row("passivity scan (400 frequencies x 401 aliases)", "s", p_i, p_l),
    ]
    for name, ctl in designs(PLANT).items():
        c = check_arms(Bench(params, seed=0, noise=False), ctl, PLANT, CHECK_STIFFNESS, CHECK_DAMPING, CHECK_INERTIA)
        far = [p for p in c.points if not c.near_onset(p)]
        agree = sum(p.predicted_stable == p.twin_stable for p in far)
        ons = [o for o in c.onsets if math.isfinite(o.twin_nm_per_rad)]
        worst = max((o.relative_difference for o in ons), default=math.nan)
        each = ", ".join(f"{o.model_nm_per_rad:.3g}/{o.twin_nm_per_rad:.3g} at {o.damping_nms_per_rad:g}" for o in ons)
        rows.append(
            Row(
                f"twin check {name}: verdicts agree / far from onset",
                "",
                np.array([agree]),
                np.array([]),
                note=f"{agree} of {len(far)} ({len(c.points)} points); onsets model/twin {each}: within "
                f"{worst:.1%} (worst of {len(ons)}; 10 % asked)",
            )
        )
    return rows


if __name__ == "__main__":
    print_rows("rdht hri", main())
