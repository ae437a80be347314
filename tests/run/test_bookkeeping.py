"""Sequence bookkeeping (rdht.run.bookkeeping): every datagram classified and counted, across the wrap."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rdht.run.bookkeeping import SequenceTracker


def test_tracker_classifies_and_counts():
    t = SequenceTracker(max_jump=20)
    got = [t.advance(s) for s in (10, 11, 11, 9, 14, 14 + 21, 15, 35)]
    assert got == [1, 1, 0, 0, 3, 0, 1, 20]
    assert (t.duplicate, t.out_of_order, t.implausible, t.lost, t.accepted) == (1, 1, 1, 2 + 19, 5)


def test_tracker_across_the_wrap():
    t = SequenceTracker(max_jump=5)
    assert [t.advance(s) for s in (2**32 - 2, 2**32 - 1, 0, 2, 2**32 - 1)] == [1, 1, 1, 2, 0]
    assert t.lost == 1 and t.out_of_order == 1


@given(st.lists(st.integers(0, 2**32 - 1), min_size=1, max_size=60), st.integers(1, 50))
def test_tracker_accounts_for_every_datagram(seqs, max_jump):
    # every seq is accepted or counted once; accepted advances sum to the span covered
    t = SequenceTracker(max_jump)
    adv = [t.advance(s) for s in seqs]
    assert t.accepted + t.duplicate + t.out_of_order + t.implausible == len(seqs)
    assert sum(adv) == t.accepted + t.lost
    assert all(0 <= a <= max_jump for a in adv)
    assert (t.last - t.first) % 2**32 == sum(adv) - 1


def test_tracker_validates():
    with pytest.raises(ValueError, match="max_jump must be an integer >= 1"):
        SequenceTracker(0)
