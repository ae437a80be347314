"""Docstrings: every public argument of the main API is documented (numpydoc Parameters section),
and what module docstrings state about the code is true of it. The suite's only assertions on
docstrings are here."""

import inspect
import math
import re

import numpy as np
import pytest

from rdht.control import ctlfile, structures
from rdht.control.controller import TorqueController
from rdht.control.tuning import discretize_pid, tune, tune_discrete
from rdht.ident import excitation
from rdht.ident.fit import fit_sopdt
from rdht.ident.frf import estimate_frf
from rdht.ident.io import read_log
from rdht.model.plant import PlantModel
from rdht.twin.bench import Bench

DOCUMENTED = [
    PlantModel,
    tune,
    discretize_pid,
    TorqueController,
    estimate_frf,
    fit_sopdt,
    read_log,
    excitation.chirp,
    Bench,
]

# Known gaps, each reported to the module's owner; the last test keeps this list honest.
KNOWN_UNDOCUMENTED = {("estimate_frf", "warn")}

#: Table I's 150 cm plant, the plant the structures docstring speaks of
PLANT_150 = PlantModel.from_table1(150)


def _parameters_section(doc: str) -> str:
    m = re.search(r"^Parameters\n-+\n(.*?)(?=^\w[\w ]*\n-+\n|\Z)", doc, re.M | re.S)
    return m.group(1) if m else ""


def _documented(doc: str, name: str) -> bool:
    """``name`` starts a numpydoc parameter line ("name : type" or "a, name : type")."""
    return re.search(rf"^(\w+, )*{re.escape(name)}(, \w+)* ?:", _parameters_section(doc), re.M) is not None


def _arguments(obj):
    target = obj.__init__ if inspect.isclass(obj) else obj
    return [n for n in inspect.signature(target).parameters if n not in ("self", "args", "kwargs")]


@pytest.mark.parametrize("obj", DOCUMENTED, ids=lambda o: o.__name__)
def test_every_argument_is_documented(obj):
    doc = inspect.getdoc(obj) or ""
    assert _parameters_section(doc), f"{obj.__name__}: no numpydoc Parameters section"
    for name in _arguments(obj):
        if (obj.__name__, name) in KNOWN_UNDOCUMENTED:
            continue
        assert _documented(doc, name), f"{obj.__name__}: argument {name!r} is not documented"


def test_the_check_fires_and_the_known_gaps_are_real():
    assert _documented("Parameters\n----------\nx, y : float\n    Both.\n", "y")
    # a name that only appears in prose does not count
    assert not _documented("Parameters\n----------\nx : float\n    Warn when y is large.\n", "y")
    for fname, arg in KNOWN_UNDOCUMENTED:
        obj = next(o for o in DOCUMENTED if o.__name__ == fname)
        assert arg in _arguments(obj) and not _documented(inspect.getdoc(obj), arg), (fname, arg)


def test_structures_docstring_states_the_true_gain_of_F_at_100_hz():
    """Was a bug (src/rdht/control/structures.py:45): the module docstring says '|F| is ~0.02 at
    100 Hz on the 150 cm plant'; the designed F has |F(100 Hz)| = 0.15 (README: 0.17 on the
    design model), about 8x more."""
    f = structures.design_filter(PLANT_150, tune_discrete(PLANT_150, 25.0, 0.7071, 1e-3))
    mag = abs(structures.filter_transfer(f, np.exp(2j * math.pi * 100.0 * 1e-3)))
    assert "~0.02 at 100 Hz" not in structures.__doc__ or abs(mag - 0.02) < 0.01, mag


def test_ctlfile_schema_shows_version_2():
    """Was a bug (src/rdht/control/ctlfile.py:7): the schema headed 'version 2' shows "version": 1."""
    schema = ctlfile.__doc__.split("::", 1)[1]
    assert '"version": 2' in schema


def _undocumented(src):
    """Public definitions (module, class, function, method; a name without a leading underscore
    inside public parents) of the package below ``src`` that have no docstring. The generated
    kernel is left out: its text is the code generator's, checked against it elsewhere."""
    import ast
    import pathlib

    missing = []
    for path in sorted(pathlib.Path(src).rglob("*.py")):
        if path.name == "_kernel_generated.py":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        if not ast.get_docstring(tree):
            missing.append(f"{path.name}: module")
        stack = [(tree, "")]
        while stack:
            node, prefix = stack.pop()
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                    if child.name.startswith("_"):
                        continue
                    if not ast.get_docstring(child):
                        missing.append(f"{path.name}:{child.lineno} {prefix}{child.name}")
                    if isinstance(child, ast.ClassDef):
                        stack.append((child, f"{prefix}{child.name}."))
    return missing


def test_every_public_definition_has_a_docstring():
    import pathlib

    assert _undocumented(pathlib.Path(__file__).resolve().parents[1] / "src" / "rdht") == []


def test_the_docstring_check_sees_a_missing_one(tmp_path):
    (tmp_path / "m.py").write_text('"""Doc."""\n\nclass A:\n    """Doc."""\n\n    def f(self):\n        pass\n')
    assert _undocumented(tmp_path) == ["m.py:6 A.f"]
