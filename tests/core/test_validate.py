"""rdht._validate: every validator fires with the parameter's name, its value and the constraint."""

import re

import pytest

from rdht import _validate
from rdht._validate import InputError
from rdht.ident.io import LogError
from rdht.model.plant import PlantModel


@pytest.mark.parametrize(
    "value, needle",
    [
        (10**400, "freq_hz must be a finite number, got an integer of 401 digits"),
        ("abc", "freq_hz must be a number, got str"),
        (None, "freq_hz must be a number, got NoneType"),
        (True, "freq_hz must be a number, got bool"),
        (float("nan"), "freq_hz must be a finite number > 0"),
    ],
)
def test_wrong_types_and_big_ints_name_the_parameter(value, needle):
    with pytest.raises(InputError, match=re.escape(needle)):
        PlantModel(freq_hz=value, zeta=0.1, delay_s=0.0)


def test_validate_functions_fire():
    with pytest.raises(InputError, match="x must be a finite number >= 0"):
        _validate.non_negative("x", -1.0)
    with pytest.raises(InputError, match="x must be a finite number, got inf"):
        _validate.finite("x", float("inf"))
    assert issubclass(InputError, ValueError) and issubclass(LogError, InputError)
