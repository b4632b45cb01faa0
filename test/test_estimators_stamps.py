"""StampGuard: message stamps decide, with duplicates, late messages and jumps told apart."""

from hypothesis import given
from hypothesis import strategies as st
from navkf_ros.core.estimators.stamps import StampGuard, StampVerdict
import pytest


def test_classification():
    """Newer is taken, equal is a duplicate, a little older is late, much older a jump."""
    guard = StampGuard(jump_back_s=1.0)
    assert guard.classify(5.0) is StampVerdict.ACCEPT and guard.last_s is None
    guard.accept(5.0)
    assert guard.classify(5.02) is StampVerdict.ACCEPT
    assert guard.classify(5.0) is StampVerdict.DUPLICATE
    assert guard.classify(4.5) is StampVerdict.OUT_OF_ORDER
    assert guard.classify(3.9) is StampVerdict.JUMP_BACK
    assert guard.classify(float('nan')) is StampVerdict.NOT_FINITE
    guard.reset()
    assert guard.classify(0.0) is StampVerdict.ACCEPT
    with pytest.raises(ValueError):
        StampGuard(0.0)


@given(st.lists(st.floats(min_value=0.0, max_value=100.0), min_size=1, max_size=50))
def test_accepted_stamps_strictly_increase(stamps):
    """Whatever arrives, the stamps accepted (without jumps) form an increasing sequence."""
    guard = StampGuard(jump_back_s=1e9)
    taken = []
    for t in stamps:
        if guard.classify(t) is StampVerdict.ACCEPT:
            guard.accept(t)
            taken.append(t)
    assert taken == sorted(set(taken)) and taken[0] == stamps[0]
