"""Test support for the two-section model-error filter F = F1 F2: the plant, a general F with
both sections non-identity, and the controllers and input stream the tests compare."""

import numpy as np

from rdht.control import equations as eq
from rdht.control.controller import TorqueController
from rdht.control.tuning import tune_discrete
from rdht.model.plant import PlantModel

#: Table I's 150 cm plant
PLANT = PlantModel.from_table1(150)
#: both sections non-identity in every coefficient (stable: |a2| < 1, |a1| < 1 + a2), so every
#: f2* parameter and both f2z* states are exercised
GENERAL = eq.ErrorFilter(eq.Biquad(0.6, 0.3, 0.1, -0.4, 0.05), eq.Biquad(0.7, -0.2, 0.5, 0.3, -0.2))


def pid():
    """The paper's discrete PID for PLANT and the target (25 Hz, 0.7071) at 1 kHz."""
    return tune_discrete(PLANT, 25.0, 0.7071, 1e-3)


def general(**kw):
    """A controller for PLANT running the GENERAL filter (``kw``: TorqueController options)."""
    return TorqueController(pid(), model=PLANT, error_filter=GENERAL, **kw)


def filtered(**opts):
    """The filtered Smith design for PLANT (``opts``: its structure options)."""
    return TorqueController.design(PLANT, 25.0, 0.7071, structure="filtered_smith", structure_options=opts or None)


def stream(ctl, n=400, seed=0):
    """``ctl``'s commands for a seeded square-wave setpoint and noise measurement, n samples."""
    rng = np.random.default_rng(seed)
    r = np.where((np.arange(n) // 100) % 2 == 1, 3.0, -1.0) + 0.05 * rng.standard_normal(n)
    y = 0.5 * rng.standard_normal(n)
    return np.array([ctl.step(float(a), float(b)) for a, b in zip(r, y, strict=True)])
