"""A Ctrl-C that lands in a finalizer is not lost (dexvil.core.interrupts)."""

from __future__ import annotations

import signal
import sys
import time

import pytest

from dexvil.core.interrupts import interrupts_kept


class InterruptedFinalizer:
    """Its `__del__` raises SIGINT in this thread, so Ctrl-C lands inside it whatever the machine's load."""

    def __del__(self) -> None:
        signal.raise_signal(signal.SIGINT)  # delivered before it returns; Python's handler runs here
        end = time.monotonic() + 0.1
        while time.monotonic() < end:
            pass


@pytest.fixture(autouse=True)
def ctrl_c_as_in_a_terminal():
    """Python's own SIGINT handler, whatever this process inherited (a job started in the background with `&`
    ignores SIGINT, and then no Ctrl-C ever reaches Python), the inherited one restored afterwards."""
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, inherited)


def ctrl_c_in_a_finalizer() -> float:
    """Ctrl-C while a finalizer runs, then sleep; returns the seconds slept."""
    finalizer = InterruptedFinalizer()
    del finalizer
    start = time.monotonic()
    time.sleep(1.5)
    return time.monotonic() - start


def test_without_the_guard_python_drops_a_ctrl_c_raised_in_a_finalizer():
    """The behaviour guarded against (so the next test can fail): Python reports it as unraisable and goes on."""
    seen = []
    previous, sys.unraisablehook = sys.unraisablehook, seen.append
    try:
        assert ctrl_c_in_a_finalizer() >= 1.5
    finally:
        sys.unraisablehook = previous
    assert [unraisable.exc_type for unraisable in seen] == [KeyboardInterrupt]


def test_a_ctrl_c_dropped_in_a_finalizer_is_raised_again_in_ordinary_code():
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt), interrupts_kept():
        ctrl_c_in_a_finalizer()
        pytest.fail("the interrupt was lost")
    assert time.monotonic() - start < 1.2, "raised again right after the finalizer returned"


def test_other_unraisable_errors_still_reach_the_previous_hook_and_the_hook_is_restored():
    class Failing:
        def __del__(self) -> None:
            raise ValueError("from a finalizer")

    seen = []
    previous, sys.unraisablehook = sys.unraisablehook, seen.append
    try:
        with interrupts_kept():
            failing = Failing()
            del failing
        assert sys.unraisablehook == seen.append
    finally:
        sys.unraisablehook = previous
    assert [str(unraisable.exc_value) for unraisable in seen] == ["from a finalizer"]


def test_nothing_is_raised_after_the_block_ends():
    with interrupts_kept(delay=0.2):
        sys.unraisablehook(type("Unraisable", (), {"exc_type": KeyboardInterrupt})())  # as if one was dropped
    try:
        time.sleep(0.5)  # the redelivery would have come by now
    except KeyboardInterrupt:
        pytest.fail("an interrupt was raised after the block")
