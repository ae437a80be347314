"""The order the xdist workers take the suite's modules in (tests/module_schedule.py): heaviest
first by the costs file, each unit whole and in its own order, every listed module real."""

import pathlib

import pytest
from module_schedule import COSTS_FILE, heaviest_first, read_costs, read_no_jit, scope_of

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_every_module_in_the_costs_file_exists():
    costs = read_costs()
    assert costs, f"{COSTS_FILE} lists no module"
    assert read_no_jit() <= set(costs)
    missing = [m for m in costs if not (ROOT / m).is_file()]
    assert not missing, f"renamed or removed, still in {COSTS_FILE.name}: {missing}"
    assert all(s >= 0 for s in costs.values())


def test_units_are_ordered_heaviest_first_and_kept_whole():
    ids = [
        "tests/a/test_light.py::test_1",
        "tests/a/test_light.py::test_2",
        "tests/a/test_light.py::test_3",
        "tests/b/test_heavy.py::test_1",
        "tests/b/test_heavy.py::Case::test_1",
        "tests/b/test_heavy.py::Case::test_2",
        "tests/c/test_unlisted.py::test_1",
        "tests/c/test_unlisted_more.py::test_1",
        "tests/c/test_unlisted_more.py::test_2",
        "src/pkg/mod.py::pkg.mod.f",
        "tests/b/test_heavy.py::test_2",  # a unit's tests need not be adjacent in the collection
    ]
    costs = {"tests/b/test_heavy.py": 9.0, "tests/a/test_light.py": 1.0}
    order = heaviest_first(ids, costs)
    assert sorted(order) == list(range(len(ids)))
    got = [ids[i] for i in order]
    assert got == [
        # the heavy module's units (equal cost): more tests first, then collection order; each
        # unit's tests in their collection order
        "tests/b/test_heavy.py::test_1",
        "tests/b/test_heavy.py::test_2",
        "tests/b/test_heavy.py::Case::test_1",
        "tests/b/test_heavy.py::Case::test_2",
        "tests/a/test_light.py::test_1",
        "tests/a/test_light.py::test_2",
        "tests/a/test_light.py::test_3",
        # unlisted units cost 0: xdist's own rule, more tests first, then collection order
        "tests/c/test_unlisted_more.py::test_1",
        "tests/c/test_unlisted_more.py::test_2",
        "tests/c/test_unlisted.py::test_1",
        "src/pkg/mod.py::pkg.mod.f",
    ]
    # each unit is contiguous in the new order
    scopes = [scope_of(n) for n in got]
    assert len(set(scopes)) == len([s for i, s in enumerate(scopes) if i == 0 or s != scopes[i - 1]])


def test_no_costs_keep_xdists_order():
    ids = ["t/x.py::a", "t/y.py::a", "t/y.py::b", "t/z.py::a"]
    assert [ids[i] for i in heaviest_first(ids, {})] == ["t/y.py::a", "t/y.py::b", "t/x.py::a", "t/z.py::a"]


def test_a_malformed_costs_file_says_where(tmp_path):
    path = tmp_path / "costs.txt"
    path.write_text("# a comment\n1.5 tests/x.py\n\ntests/y.py\n")
    with pytest.raises(ValueError, match=r"costs\.txt:4: expected 'SECONDS PATH'"):
        read_costs(path)
    assert read_costs(tmp_path / "absent.txt") == {}
    path.write_text("1.5 tests/x.py  # trailing comment\n")
    assert read_costs(path) == {"tests/x.py": 1.5}


def test_nojit_modules_go_first_each_group_heaviest_first():
    ids = ["t/a.py::x", "t/b.py::x", "t/c.py::x", "t/d.py::x", "t/d.py::y", "t/e.py::x"]
    costs = {"t/a.py": 9.0, "t/b.py": 1.0, "t/c.py": 5.0, "t/d.py": 2.0}
    got = [ids[i] for i in heaviest_first(ids, costs, frozenset({"t/b.py", "t/d.py"}))]
    assert got == ["t/d.py::x", "t/d.py::y", "t/b.py::x", "t/a.py::x", "t/c.py::x", "t/e.py::x"]
    # without a first group: heaviest first over all
    got = [ids[i] for i in heaviest_first(ids, costs)]
    assert got == ["t/a.py::x", "t/c.py::x", "t/d.py::x", "t/d.py::y", "t/b.py::x", "t/e.py::x"]


def test_the_nojit_mark_is_read_and_nothing_else_is_accepted(tmp_path):
    path = tmp_path / "costs.txt"
    path.write_text("2.0 tests/x.py nojit\n1.5 tests/y.py\n0.5 tests/z.py nojit  # cheap\n")
    assert read_costs(path) == {"tests/x.py": 2.0, "tests/y.py": 1.5, "tests/z.py": 0.5}
    assert read_no_jit(path) == {"tests/x.py", "tests/z.py"}
    assert read_no_jit(tmp_path / "absent.txt") == frozenset()
    path.write_text("2.0 tests/x.py jit\n")
    with pytest.raises(ValueError, match=r"costs\.txt:1: expected 'SECONDS PATH' or 'SECONDS PATH nojit'"):
        read_no_jit(path)
