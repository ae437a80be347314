"""The loop analysis (rdht.control.analysis) follows both sections of F, including all-zero ones."""

import numpy as np
import pytest
from two_section_filter import GENERAL, PLANT
from two_section_filter import pid as _pid

from rdht.control import analysis, structures
from rdht.control import equations as eq
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel


@pytest.mark.parametrize(
    "filt",
    [
        GENERAL,
        "designed",
        eq.ErrorFilter(eq.Biquad(0.5, 0.5, 0.0, 0.0, 0.0), eq.Biquad(1.0, 0.0, 0.0, -0.3, 0.0)),  # trailing zeros
    ],
)
def test_analysis_follows_both_sections(filt):
    """analysis.closed_loop_response (loop polynomials with Fn, Fd of both sections) is the
    response of the kernel's linear state space closed with a true plant that differs from the
    model (with an exact model F would not show in y/r)."""
    if filt == "designed":
        filt = structures.design_filter(PLANT, _pid())
    ctl = TorqueController(_pid(), model=PLANT, error_filter=filt, torque_limit=1e6)
    true = PlantModel(28.0, 0.12, 4.4e-3, gain=1.2)
    dp = true.discretize(ctl.dt)
    a, b, c, d = ctl.linear_state_space()
    na, n = a.shape[0], dp.delay_samples
    m = na + 2 + n + 1  # controller, plant, the commands u[k-1] .. u[k-n-1]
    cp = np.zeros(m)
    cp[na : na + 2] = dp.c  # y = C xp
    u = np.zeros(m + 1)  # u over (closed-loop state, setpoint)
    u[:na] = c[0]
    u[:m] += d[0, 1] * cp
    u[m] = d[0, 0]
    eye = np.eye(m + 1)
    past = lambda j: u if j == 0 else eye[na + 2 + j - 1]  # noqa: E731  u[k - j]
    big = np.zeros((m, m + 1))
    big[:na, :na] = a
    big[:na, :m] += np.outer(b[:, 1], cp)
    big[:na, m] = b[:, 0]
    for i in range(2):
        big[na + i, na : na + 2] = dp.phi[i]
        big[na + i] += dp.gamma_a[i] * past(n + 1) + dp.gamma_b[i] * past(n)
    for j in range(1, n + 2):
        big[na + 2 + j - 1] = past(j - 1)
    acl, bcl = big[:, :m], big[:, m]
    freqs = np.array([1.0, 5.0, 20.0, 32.0, 60.0, 150.0])
    h_ss = np.array([cp @ np.linalg.solve(z * np.eye(m) - acl, bcl) for z in np.exp(2j * np.pi * freqs * ctl.dt)])
    h = analysis.closed_loop_response(ctl, true, freqs)
    # two exact evaluations of one rational function away from its poles: rounding only
    assert np.allclose(h, h_ss, rtol=1e-8, atol=1e-12), np.max(np.abs(h - h_ss))


@pytest.mark.parametrize(
    "filt",
    [
        eq.Biquad(0.0, 0.0, 0.0, 0.0, 0.0),
        eq.ErrorFilter(eq.Biquad(0.5, 0.2, 0.0, 0.0, 0.0), eq.Biquad(0.0, 0.0, 0.0, 0.3, 0.0)),
    ],
)
def test_analysis_of_a_zero_filter_section(filt):
    """Was a bug (src/rdht/control/structures.py:78 filter_num_q): np.trim_zeros(..., "b") trims a
    numerator that is all zeros (F = 0: a valid Biquad the kernel runs, e = r - y0) to an
    empty array, and every analysis then raises "Coefficient array is empty" (before the
    change filter_num_q returned [b0, b1, b2] and F = 0 analysed as the open predictor)."""
    ctl = TorqueController(_pid(), model=PLANT, error_filter=filt, design_only=True)
    poles = analysis.closed_loop_poles(ctl, PLANT)
    assert np.all(np.isfinite(poles))
    h = analysis.closed_loop_response(ctl, PLANT, [1.0, 10.0])
    assert np.all(np.isfinite(h))


def test_horner_is_numpys_polyval_bit_for_bit():
    """filters.horner (in place) gives numpy's polyval's numbers, on a large grid and a scalar,
    for the degrees the loop evaluates (a constant, F's and the plant's quadratics, a delay's
    long numerator with leading zeros)."""
    import numpy as np
    from numpy.polynomial import polynomial as P

    from rdht.control.filters import horner

    rng = np.random.default_rng(7)
    q = np.exp(-1j * rng.uniform(0.0, np.pi, 100_000)) * rng.uniform(0.5, 1.0, 100_000)
    for c in ([2.5], [1.0, -1.9, 0.95], [0.0, 0.3, -0.2], [0.0] * 7 + [1e-3, 0.4, -0.2], rng.normal(size=12)):
        assert horner(q, c).tobytes() == P.polyval(q, c).tobytes()
        for one in (q[3], np.asarray(q[3]), complex(q[3])):
            assert complex(horner(one, c)) == complex(P.polyval(one, c))
    for c in ([0.0], [-3.0], [1.0]):  # a constant on a real grid keeps polyval's dtype too
        x = rng.uniform(-1.0, 1.0, 50)
        assert horner(x, c).dtype == P.polyval(x, c).dtype and horner(x, c).tobytes() == P.polyval(x, c).tobytes()


def test_skipping_the_identity_sections_of_F_changes_no_bit():
    """The loop evaluates F on its grids without its leading identity sections (smith's two,
    or one before a designed section): the same numbers, bit for bit, as the product over every
    section; an identity after a designed section is still multiplied in."""
    from rdht.control.filters import filter_sections_q, horner
    from rdht.control.loop import _sections_on

    rng = np.random.default_rng(3)
    q = np.exp(-1j * rng.uniform(0.0, np.pi, 5000))
    designed = structures.design_filter(PLANT, _pid()).sections[0]
    for filt in (
        eq.ErrorFilter(),
        eq.ErrorFilter(eq.Biquad(), designed),
        eq.ErrorFilter(designed, eq.Biquad()),
        structures.design_filter(PLANT, _pid()),
        GENERAL,
    ):
        sections = filter_sections_q(filt)
        plain = np.ones_like(q)
        for num, den in sections:
            plain = plain * horner(q, num) / horner(q, den)
        assert _sections_on(sections, q).tobytes() == plain.tobytes()
