"""TorqueController.step takes real numbers only: text a float() would parse is a caller's bug."""

import pytest

from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel


@pytest.mark.parametrize("bad", ["1", "nan", b"1", bytearray(b"2")])
def test_step_rejects_text_that_float_would_parse(bad):
    """The fast path cast with float(), so step("1", 0.0) ran as 1.0 and step("nan", ...) as a
    non-finite setpoint: a str is a caller's bug, a TypeError like None or a list."""
    c = TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071)
    with pytest.raises(TypeError, match="setpoint must be a real number"):
        c.step(bad, 0.0)
    with pytest.raises(TypeError, match="measurement must be a real number"):
        c.step(0.0, bad)
    import numpy as np

    ref = c.copy()
    for sp, m in [(1, 0), (True, np.float32(0.5)), (np.float64(1.0), 0.25), (1.0, 0.25)]:
        assert c.step(sp, m) == ref.step(float(sp), float(m))
