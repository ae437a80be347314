"""The "Beyond the paper" comparisons: each row's metrics.json form, and the report's tables, one
per run of rows with the same two columns, each headed by what its values are."""

from __future__ import annotations

import math

from rdht.paper.beyond.comparisons import AGAINST_TARGET, SIDE_BY_SIDE, Row
from rdht.paper.beyond.report import tables


def _row(quantity, a, b, ok, columns=SIDE_BY_SIDE):
    return Row("beyond_x", quantity, a, b, "no worse", ok, columns)


def test_a_row_is_stored_under_the_metrics_json_keys():
    d = _row("peak (Nm)", 1.5, 1.25, True).as_dict()
    # the keys (and their order) are metrics.json's contract for "beyond" comparisons
    assert list(d) == ["section", "quantity", "paper", "reproduced", "tolerance", "pass", "columns"]
    assert d["pass"] is True and d["columns"] == list(SIDE_BY_SIDE)


def test_one_table_per_run_of_rows_with_the_same_columns():
    rows = [
        _row("a", 1.0, 2.0, True),
        _row("b", 3.0, 4.0, False),
        _row("c", 4.321, 5.3, True, AGAINST_TARGET),
        _row("d", 1.0, 1.0, True),
    ]
    out = tables(rows)
    assert len(out) == 3  # a+b, c, d: a new head wherever the columns change
    heads = [t.splitlines()[0] for t in out]
    assert heads[0] == "| quantity | smith (the paper's design) | filtered_smith | requirement | verdict |"
    assert heads[1] == "| quantity | G_t (the target) | the structure on the twin | requirement | verdict |"
    assert heads[2] == heads[0]
    body = out[0].splitlines()[2:]
    assert body == ["| a | 1 | 2 | no worse | met |", "| b | 3 | 4 | no worse | **not met** |"]


def test_cells_say_yes_no_and_n_a_and_escape_pipes():
    (t,) = tables([_row("max |T_o - T_sp|", math.nan, True, True), _row("x", False, 0.123456, False)])
    lines = t.splitlines()[2:]
    assert lines[0] == "| max \\|T_o - T_sp\\| | n/a | yes | no worse | met |"
    assert lines[1] == "| x | no | 0.1235 | no worse | **not met** |"
