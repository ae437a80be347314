"""Setpoint specifications (rdht.run.setpoints): sizes bounded before allocating, steps that
would never happen refused."""

import pytest


@pytest.mark.parametrize("spec", ["step:1", "sine:1:1", "chirp:0:10:1"])
def test_run_duration_beyond_the_sample_limit_is_refused_before_allocating(spec):
    """rdht run --duration 1e9 was a 7 TiB MemoryError traceback."""
    from rdht._validate import InputError
    from rdht.ident.excitation import MAX_SAMPLES
    from rdht.run.setpoints import parse_setpoint

    with pytest.raises(InputError, match=f"more than the limit of {MAX_SAMPLES:,}"):
        parse_setpoint(spec, 1e9, 1e-3)
    assert parse_setpoint(spec, 2.0, 1e-3).values.size == 2000


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("step:1@", "T0 after '@' is missing"),
        ("step:1@1e9", "so the step would never happen"),
        ("step:1@2", "so the step would never happen"),
    ],
)
def test_step_setpoint_that_never_steps_is_refused(spec, needle):
    """step:1@1e9 on a 2 s run (and step:1@, read as T0 = 0) ran without a word."""
    from rdht._validate import InputError
    from rdht.run.setpoints import parse_setpoint

    with pytest.raises(InputError, match=needle):
        parse_setpoint(spec, 2.0, 1e-3)
    v = parse_setpoint("step:1@1.999", 2.0, 1e-3).values
    assert v[-1] == 1.0 and v[-2] == 0.0
