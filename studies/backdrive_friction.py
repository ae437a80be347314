"""The input side's Coulomb friction that gives fig. 8's open-loop bound: the twin's backdrive
(``rdht.paper.experiments.backdrive``, the link moved +/- 20 deg at 0.25 Hz, the largest error
over T_sp = 0, 2, 4 Nm) per value of ``transmission.input_coulomb_friction_nm``, with the
controller designed from the twin's own clamped chirp (150 cm, sampled fit), and the value at
which the open loop's bound is the paper's 0.6 Nm (linear interpolation between the grid's two
neighbours). The open loop feels all friction and the hose's flow resistance, so the value
depends on the hose friction factor; the closed loop's bound and the ratio are printed beside it.

Not a test: ``python studies/backdrive_friction.py [twin.json]`` prints one row per value (for
the paper bench, or the bench a twin file describes).
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from rdht.model import constants as C
from rdht.paper import experiments as X
from rdht.twin import paper_bench, twinfile
from rdht.twin.calibrate import identify_twin

VALUES_NM = np.round(np.arange(0.12, 0.241, 0.02), 3)


def bounds_at_quarter_hz(params, plant) -> tuple[float, float]:
    """(open, closed) bound in Nm at 0.25 Hz, the largest over the setpoints fig. 8 holds."""
    out = X.backdrive(plant, X.Config(twin=params))
    cases = [v for (tsp, f), v in out.items() if f == 0.25]
    return max(v["open"].bound_nm for v in cases), max(v["closed"].bound_nm for v in cases)


def input_friction_for_open_bound(params) -> tuple[float, list[str]]:
    """The input Coulomb friction (Nm) at which ``params``' open-loop bound at 0.25 Hz is the
    paper's, and one line per value of the grid."""
    plant = identify_twin(params, hose_lengths_m=(1.5,), model="sampled")[1.5].plant
    target = C.PAPER_BACKDRIVE_OPEN_LOOP_NM
    rows = [f"design model {plant.freq_hz:.2f} Hz, zeta {plant.zeta:.4f}; open-loop target {target:g} Nm"]
    opens = []
    for fc in VALUES_NM:
        p = replace(params, transmission=replace(params.transmission, input_coulomb_friction_nm=float(fc)))
        o, c = bounds_at_quarter_hz(p, plant)
        opens.append(o)
        rows.append(f"input_coulomb_friction_nm = {fc:.2f}: open {o:.3f} Nm, closed {c:.3f} Nm, ratio {o / c:.2f}")
    if not np.all(np.diff(opens) > 0.0) or not opens[0] <= target <= opens[-1]:
        # np.interp would return the grid's edge: a value the data does not give
        raise SystemExit(
            f"the open-loop bound is not increasing across input_coulomb_friction_nm = "
            f"{VALUES_NM[0]:g}-{VALUES_NM[-1]:g} Nm or does not reach {target:g} Nm there "
            f"({opens[0]:.3f}-{opens[-1]:.3f} Nm): widen VALUES_NM"
        )
    value = float(np.interp(target, opens, VALUES_NM))
    rows.append(f"open-loop bound {target:g} Nm at input_coulomb_friction_nm = {value:.3f}")
    return value, rows


def main(argv: list[str]) -> None:
    """Print the bounds per friction value and the value that gives the paper's open-loop bound."""
    params = twinfile.load(argv[0]) if argv else paper_bench()
    print("\n".join(input_friction_for_open_bound(params)[1]))


if __name__ == "__main__":
    main(sys.argv[1:])
