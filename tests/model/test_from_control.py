"""PlantModel.from_control takes what PlantModel.to_control returns (python-control interop)."""

import pytest

from rdht.model.plant import PlantModel


def test_from_control_takes_what_to_control_returns():
    """PlantModel.from_control(p.to_control()) was an AttributeError ('LtiWithDelay' object has
    no attribute 'isctime'): the round trip the interop promises."""
    pytest.importorskip("control")
    from rdht._validate import InputError

    p = PlantModel(32.02, 0.0831, 3.75e-3, gain=1.3)
    q = PlantModel.from_control(p.to_control())
    for name in ("freq_hz", "zeta", "gain"):  # rounding of tf coefficients only
        assert getattr(q, name) == pytest.approx(getattr(p, name), rel=1e-12)
    assert q.delay_s == p.delay_s
    sys_, delay = p.to_control()
    assert PlantModel.from_control(sys_, delay_s=delay).delay_s == p.delay_s
    with pytest.raises(InputError, match="give the delay once"):
        PlantModel.from_control(p.to_control(), delay_s=1e-3)
    with pytest.raises(TypeError, match=r"needs a control\.TransferFunction or StateSpace"):
        PlantModel.from_control(p.to_scipy().system)
