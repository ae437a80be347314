"""The FMU wrapper's C as assembled from shared and per-version pieces: every function the FMI
standard's header declares is defined exactly once, and nothing of the assembly is left over."""

import os
import re

import pytest

from rdht.export import _fmu_c

HEADERS = os.path.join(os.path.dirname(_fmu_c.__file__), "fmi_headers")


def _declared(fmi: str) -> set[str]:
    with open(os.path.join(HEADERS, f"fmi{fmi}Functions.h"), encoding="utf-8") as fh:
        return set(re.findall(rf"FMI{fmi}_Export\s+fmi{fmi}\w+TYPE\s+(fmi{fmi}\w+);", fh.read()))


def _defined(text: str, fmi: str) -> list[str]:
    # a definition starts at column 0 (a call or declaration inside a body is indented);
    # the type-less macro instances RDHT_NO_VARIABLES(fmi3GetX, ...) define one function each
    defs = re.findall(rf"^[\w ]*?\**(fmi{fmi}\w+)\([^;]*?\)\s*\{{", text, re.M)
    return defs + re.findall(rf"^RDHT_NO_VARIABLES\((fmi{fmi}\w+),", text, re.M)


@pytest.mark.parametrize("fmi", ["3", "2"])
def test_every_declared_function_is_defined_once(fmi):
    text = _fmu_c.FMI3 if fmi == "3" else _fmu_c.FMI2
    declared = _declared(fmi)
    defined = _defined(text, fmi)
    assert len(declared) > 40  # the header was read (FMI 2 declares 44 functions, FMI 3 more)
    assert sorted(d for d in defined if defined.count(d) > 1) == []
    assert declared == set(defined)


@pytest.mark.parametrize("fmi", ["3", "2"])
def test_no_placeholder_of_the_assembly_is_left(fmi):
    text = _fmu_c.FMI3 if fmi == "3" else _fmu_c.FMI2
    assert "$" not in text
    other = "2" if fmi == "3" else "3"
    assert f"fmi{other}" not in text  # the other version's names never leak in


def test_an_unsupported_function_ignores_its_arguments_and_reports_itself():
    body = _fmu_c._unsupported_body("fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)")
    assert body == (
        "fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)\n"
        "{\n"
        "    (void)time;\n"
        '    return unsupported(instance, "fmi3SetTime");\n'
        "}"
    )
