"""The filtered Smith predictor's F design (rdht.control.structures): options validated, the
pole pair where it was asked, below Nyquist."""

import math

import numpy as np
import pytest
from two_section_filter import PLANT
from two_section_filter import pid as _pid

from rdht._validate import InputError
from rdht.control import structures
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel


@pytest.mark.parametrize(
    "opts, needle",
    [
        ({"freq_ratio": 0}, "freq_ratio must be a finite number > 0"),
        ({"freq_ratio": -1.2}, "freq_ratio must be a finite number > 0"),
        ({"freq_ratio": math.nan}, "freq_ratio must be a finite number > 0"),
        ({"freq_ratio": math.inf}, "freq_ratio must be a finite number > 0"),
        ({"freq_ratio": 10.5}, "<= 10"),
        ({"freq_ratio": True}, "freq_ratio must be a number, got bool"),
        ({"freq_ratio": "1.2"}, "freq_ratio must be a number, got str"),
        ({"zeta": 0.0}, "zeta must be a finite number > 0"),
        ({"zeta": -0.5}, "zeta must be a finite number > 0"),
        ({"zeta": 11.0}, "<= 10"),
        ({"zeta": False}, "zeta must be a number, got bool"),
        ({"zeta": None}, "zeta must be a number"),
        ({"ratio": 1.0}, "takes only the options 'freq_ratio' and 'zeta', got ['ratio']"),
        ({"freq_ratio": 1.2, "zeta_f": 0.5}, "got ['zeta_f']"),
    ],
)
def test_bad_structure_options_are_one_line_input_errors(opts, needle):
    with pytest.raises(InputError) as exc:
        TorqueController.design(
            PLANT, 25.0, 0.7071, structure="filtered_smith", structure_options=opts, design_only=True
        )
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_smith_takes_no_options():
    with pytest.raises(InputError, match="takes no options"):
        TorqueController.design(PLANT, 25.0, 0.7071, structure="smith", structure_options={"zeta": 0.5})


@pytest.mark.parametrize("zeta", [0.3, 1.0, 2.0])
def test_filter_pole_pair_has_the_asked_frequency_and_damping(zeta):
    """D(q) = 1 + a1 q + a2 q^2 has its roots z = e^{s_f dt} with |s_f| = freq_ratio w and
    damping zeta (critically and over-damped included); F(1) = 1 and F(p) Q(p) = 1."""
    pid = _pid()
    f = structures.design_filter(PLANT, pid, freq_ratio=1.3, zeta=zeta)
    assert f.first.a1 == f.second.a1 and f.first.a2 == f.second.a2
    assert f.second.b0 == 1.0 and f.second.b1 == 0.0 and f.second.b2 == 0.0
    s = np.log(np.roots([1.0, f.first.a1, f.first.a2]).astype(complex)) / 1e-3
    w = 2 * math.pi * PLANT.freq_hz * 1.3
    if zeta < 1.0:
        assert np.allclose(np.abs(s), w, rtol=1e-9) and np.allclose(-s.real / np.abs(s), zeta, rtol=1e-9)
    else:  # real roots -w (zeta +/- sqrt(zeta^2 - 1)): their product is w^2, their sum -2 zeta w
        assert math.isclose(np.prod(s).real, w * w, rel_tol=1e-9)
        assert math.isclose(np.sum(s).real, -2 * zeta * w, rel_tol=1e-9)
    assert abs(structures.filter_transfer(f, 1.0) - 1.0) < 1e-12
    dp = PLANT.discretize(1e-3)
    p = max(np.linalg.eigvals(dp.phi), key=lambda z: z.imag)
    fq = structures.filter_transfer(f, p) * structures.q_transfer(pid, dp, p)
    assert abs(fq - 1.0) < 1e-9


def test_filter_pole_pair_beyond_nyquist_is_refused():
    """Was a bug (src/rdht/control/structures.py filter_poles, ~line 153): the pair asked at
    freq_ratio x the plant's frequency (freq_ratio up to 10 is accepted) is sampled without
    checking that its frequency lies below Nyquist; beyond it e^{s_f dt} aliases to a lower
    frequency than asked, silently. Here a 100 Hz plant at dt = 1 ms with freq_ratio 8: the
    damped frequency asked is 693 Hz, above the 500 Hz Nyquist frequency."""
    plant = PlantModel(100.0, 0.05, 1.5e-3)
    try:
        a1, a2 = structures.filter_poles(plant, 1e-3, freq_ratio=8.0, zeta=0.5)
    except InputError:
        return  # refused: fine
    angle = np.max(np.angle(np.roots([1.0, a1, a2]).astype(complex)))  # in [0, pi]
    asked = 2 * math.pi * 100.0 * 8.0 * math.sqrt(1 - 0.5**2) * 1e-3
    assert math.isclose(angle, asked, rel_tol=1e-9), f"asked {asked:.3f} rad/sample, got {angle:.3f} (aliased)"
