"""Setpoint specifications (rdht.run.setpoints): the forms and files, sizes bounded before
allocating, and every malformed or never-stepping setpoint refused."""

import numpy as np
import pytest

from rdht._validate import InputError
from rdht.ident.excitation import chirp
from rdht.run.setpoints import parse_setpoint


def test_setpoint_forms():
    dt = 1e-3
    s = parse_setpoint("step:2.5@0.1", 0.2, dt).values
    assert s.size == 200 and s[99] == 0.0 and s[100] == 2.5 and s[-1] == 2.5
    assert np.all(parse_setpoint("step:-1", 0.01, dt).values == -1.0)
    t = np.arange(500) * dt
    np.testing.assert_allclose(
        parse_setpoint("sine:10:2:0.5", 0.5, dt).values, 0.5 + 2 * np.sin(2 * np.pi * 10 * t), rtol=0, atol=1e-12
    )
    np.testing.assert_array_equal(
        parse_setpoint("chirp:1:50:0.5:0.2", 0.5, dt).values, chirp(1, 50, 0.5, 0.5, bias=0.2).value
    )


def test_setpoint_file(tmp_path):
    p = tmp_path / "sp.csv"
    p.write_text("t,T_d\n0,0\n0.01,1\n0.02,3\n")
    sp = parse_setpoint(f"file:{p}", None, 1e-3)
    assert sp.values.size == 21 and sp.values[5] == pytest.approx(0.5) and sp.values[15] == pytest.approx(2.0)
    q = tmp_path / "per_sample.csv"
    q.write_text("setpoint,other\n1\n2\n3\n".replace("\n1", "\n1,0").replace("\n2", "\n2,0").replace("\n3", "\n3,0"))
    assert parse_setpoint(f"file:{q}", 0.002, 1e-3).values.tolist() == [1.0, 2.0]
    with pytest.raises(ValueError, match=r"covers 0\.021 s, the run asks for 1 s"):
        parse_setpoint(f"file:{p}", 1.0, 1e-3)
    r = tmp_path / "two.csv"
    r.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="needs a column 'setpoint' or exactly one column"):
        parse_setpoint(f"file:{r}", None, 1e-3)


@pytest.mark.parametrize(
    "spec, duration_s, match",
    [
        ("ramp:1", 1.0, "unknown kind 'ramp'"),
        ("step", 1.0, "is not one of"),
        ("step:x", 1.0, "AMPL must be a number, got 'x'"),
        ("step:1@-2", 1.0, "T0 must be >= 0 s"),
        ("step:nan", 1.0, "AMPL must be finite"),
        ("sine:600:1", 1.0, r"FREQ_HZ must lie in \[0, 500\) Hz"),
        ("sine:1", 1.0, "the form is sine:FREQ_HZ:AMPL"),
        ("chirp:1:2", 1.0, "the form is chirp:F0:F1:AMPL"),
        ("chirp:1:700:1", 1.0, "f1_hz must be below the Nyquist"),
        # a step that never happens within the run (step:1@ reads as T0 = 0)
        ("step:1@", 2.0, "T0 after '@' is missing"),
        ("step:1@1e9", 2.0, "so the step would never happen"),
        ("step:1@2", 2.0, "so the step would never happen"),
    ],
)
def test_setpoint_errors(spec, duration_s, match):
    with pytest.raises(InputError, match=match):
        parse_setpoint(spec, duration_s, 1e-3)


def test_setpoint_duration_errors():
    with pytest.raises(ValueError, match="needs a duration"):
        parse_setpoint("step:1", None, 1e-3)
    with pytest.raises(ValueError, match="duration must be a finite number of seconds > 0"):
        parse_setpoint("step:1", -1.0, 1e-3)


@pytest.mark.parametrize("spec", ["step:1", "sine:1:1", "chirp:0:10:1"])
def test_run_duration_beyond_the_sample_limit_is_refused_before_allocating(spec):
    """rdht run --duration 1e9 was a 7 TiB MemoryError traceback."""
    from rdht._validate import InputError
    from rdht.ident.excitation import MAX_SAMPLES
    from rdht.run.setpoints import parse_setpoint

    with pytest.raises(InputError, match=f"more than the limit of {MAX_SAMPLES:,}"):
        parse_setpoint(spec, 1e9, 1e-3)
    assert parse_setpoint(spec, 2.0, 1e-3).values.size == 2000


def test_a_step_in_the_last_sample_steps():
    v = parse_setpoint("step:1@1.999", 2.0, 1e-3).values
    assert v[-1] == 1.0 and v[-2] == 0.0
