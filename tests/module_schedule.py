"""The order in which the xdist workers hand out the suite's modules: heaviest first.

With ``--dist loadscope`` a module (a class, for tests in one) is a unit that one worker runs
whole, and the workers take units in the order of their collection (``--no-loadscope-reorder``).
The suite's wall time is the busier worker's; handed out heaviest first (longest processing
time first), the last units to start are the small ones, and the two workers end within a
small unit of each other. xdist's own order (more tests first) hands a heavy module with few
tests out last, and the other worker waits for it.

The cost of a module is its seconds of test time (setup, call and teardown summed, as pytest's
``--durations=0`` lists them) in ``module_costs.txt`` beside this file, written by
``benchmarks/suite_costs.py`` from a run of the suite. It orders, it decides nothing else: a
module not listed (new, or below the listing's threshold) costs 0 and goes after the listed
ones, a stale cost only costs time. Units of equal cost keep xdist's rule (more tests first),
then the order of collection; the tests inside a unit keep theirs.

While numba's cache is being filled (a fresh clone: the warm-up of ``tests/conftest.py``), the
modules marked ``nojit`` in the costs file (they call no compiled function and start no process)
go first, heaviest first, and the others after them, heaviest first: the workers then run tests
while the compilation runs beside them, instead of waiting for it. The mark, too, only orders: a
module that does call a compiled function waits for the warm-up at that call.
"""

from __future__ import annotations

import pathlib

COSTS_FILE = pathlib.Path(__file__).with_name("module_costs.txt")


NO_JIT = "nojit"


def _rows(path: pathlib.Path):
    """``(seconds, module path, marked nojit)`` for each line of a costs file."""
    if not path.is_file():
        return
    for number, line in enumerate(path.read_text().splitlines(), 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        fields = text.split()
        if len(fields) not in (2, 3) or (len(fields) == 3 and fields[2] != NO_JIT):
            raise ValueError(f"{path}:{number}: expected 'SECONDS PATH' or 'SECONDS PATH {NO_JIT}', got {line!r}")
        yield float(fields[0]), fields[1], len(fields) == 3


def read_costs(path: pathlib.Path = COSTS_FILE) -> dict[str, float]:
    """``{module path: seconds}`` from a costs file: one ``SECONDS PATH`` a line (optionally
    followed by ``nojit``, see :func:`read_no_jit`), ``#`` comments.

    Parameters
    ----------
    path : pathlib.Path
        The costs file (by default ``tests/module_costs.txt``); a missing file gives no costs
        (every unit then costs 0: xdist's own order).
    """
    return {module: seconds for seconds, module, _ in _rows(path)}


def read_no_jit(path: pathlib.Path = COSTS_FILE) -> frozenset[str]:
    """The module paths a costs file marks ``nojit``: in the run that wrote it, their tests
    called no numba-compiled function in process and started no process (which might). A module
    not listed, or listed without the mark, is taken to need the compiled code.

    Parameters
    ----------
    path : pathlib.Path
        The costs file (by default ``tests/module_costs.txt``); a missing file marks none.
    """
    return frozenset(module for _, module, no_jit in _rows(path) if no_jit)


def scope_of(nodeid: str) -> str:
    """The unit a test belongs to under ``--dist loadscope`` (xdist's rule: the node id up to
    its last ``::``, a module or a class)."""
    return nodeid.rsplit("::", 1)[0]


def heaviest_first(nodeids: list[str], costs: dict[str, float], first: frozenset[str] = frozenset()) -> list[int]:
    """The positions of ``nodeids`` reordered unit by unit, heaviest unit first.

    Parameters
    ----------
    nodeids : list of str
        The collected test ids, in collection order.
    costs : dict
        Seconds per module path (the part of a node id before the first ``::``).
    first : frozenset of str
        Module paths whose units go before all others (each group heaviest first): the
        ``nojit`` modules while numba's cache is being filled (:func:`read_no_jit`).

    Returns
    -------
    list of int
        A permutation of ``range(len(nodeids))``: the units of ``first``, then the others, each
        group by decreasing cost, equal costs by decreasing number of tests, then by first
        appearance; each unit's tests contiguous and in their collection order.
    """
    first_seen: dict[str, int] = {}
    count: dict[str, int] = {}
    for i, nodeid in enumerate(nodeids):
        scope = scope_of(nodeid)
        first_seen.setdefault(scope, i)
        count[scope] = count.get(scope, 0) + 1

    def key(i: int):
        scope = scope_of(nodeids[i])
        module = nodeids[i].split("::", 1)[0]
        return (module not in first, -costs.get(module, 0.0), -count[scope], first_seen[scope], i)

    return sorted(range(len(nodeids)), key=key)
