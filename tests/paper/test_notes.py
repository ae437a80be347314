"""The report's words on the paper's experiments say which run each number comes from."""

from __future__ import annotations

from types import SimpleNamespace

from rdht.paper import notes


def _bd(open_nm, closed_nm):
    return {"open": SimpleNamespace(bound_nm=open_nm), "closed": SimpleNamespace(bound_nm=closed_nm)}


def test_the_backdrive_note_names_the_setpoint_of_the_tables_bound():
    fig8 = {
        (0.0, 0.25): _bd(0.6, 0.16),
        (2.0, 0.25): _bd(0.62, 0.19),
        (4.0, 0.25): _bd(0.61, 0.22),
        (0.0, 1.0): _bd(1, 0.44),
    }
    text = notes._largest_over_setpoints(SimpleNamespace(fig8=fig8))
    # 0.25 Hz has three setpoints: the largest closed-loop bound is the T_sp = 4 Nm run's
    assert "at 0.25 Hz are the largest over T_sp = 0, 2, 4 Nm: closed loop 0.22 Nm, at T_sp = 4 Nm" in text
    assert "open loop 0.62 Nm, at T_sp = 2 Nm." in text  # each loop's own largest
    assert "1 Hz" not in text  # one setpoint there: the T_sp = 0 sentence is already its bound
