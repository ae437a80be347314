"""Which physics sets fig. 3's second resonance: the excess of |P_p| and |P_o| over Table I's
model in 80-100 Hz on the linearised twin, and the twin's two lowest modes, per hose length,
as one parameter at a time moves from the paper bench's value.

The paper sees the second resonance in P_o (load cell) and "hardly" in P_p (pressure). The
candidates: the hose's oscillatory-flow friction, which grows with frequency (laminar flow at
high Womersley number: as the square root of the frequency, so 95 Hz has sqrt(95 / 32) times
the friction fitted at the first resonance), the load cell's damping, and the inertia of the
link on the load cell's spring. The linearised twin (``rdht.twin.linear``) answers in
milliseconds, without noise; the full run's numbers are in ``rdht reproduce``'s metrics.json.

Not a test: ``python studies/second_resonance.py`` prints one row per case.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from rdht.model.constants import TABLE_I
from rdht.twin import paper_bench
from rdht.twin.linear import linear_model

BAND_HZ = np.linspace(80.0, 100.0, 41)


def _with(params, name: str, value: float):
    group, field = name.split(".")
    return replace(params, **{group: replace(getattr(params, group), **{field: value})})


def _row(changes: dict) -> str:
    parts = []
    for cm in sorted(TABLE_I):
        p = paper_bench(cm / 100.0)
        for name, value in changes.items():
            p = _with(p, name, value)
        lin = linear_model(p)
        w, z, _ = TABLE_I[cm]
        s = 1j * BAND_HZ / w
        model = np.abs(1.0 / (s**2 + 2.0 * z * s + 1.0))
        excess = {ch: float(np.max(np.abs(lin.frequency_response(BAND_HZ, ch)) - model)) for ch in ("T_p", "T_o")}
        f, zeta = lin.modes()
        parts.append(
            f"{cm} cm: P_p {excess['T_p']:+.2f} P_o {excess['T_o']:+.2f}, modes {f[0]:.0f} Hz ({zeta[0]:.3f}) "
            f"{f[1]:.0f} Hz ({zeta[1]:.3f})"
        )
    label = ", ".join(f"{k.split('.')[1]} = {v:g}" for k, v in changes.items()) or "paper bench"
    return f"{label}\n    " + "\n    ".join(parts)


def main() -> None:
    """Print the excess and the modes for the paper bench and each one-parameter change."""
    base = paper_bench()
    ff = base.transmission.hose_friction_factor
    cases = [
        {},
        {"transmission.hose_friction_factor": ff * math.sqrt(95.0 / 32.0)},
        {"output.load_cell_damping_n_s_m": 10.0},
        {"output.link_inertia_kg_m2": 0.010},
        {"output.link_inertia_kg_m2": 0.015},
        {"output.link_inertia_kg_m2": 0.015, "transmission.hose_friction_factor": ff * math.sqrt(95.0 / 32.0)},
    ]
    for c in cases:
        print(_row(c))


if __name__ == "__main__":
    main()
