"""A stop from outside (SIGINT, SIGTERM, the time limit) reaches the command line wherever the
main thread is when it comes, a handler of ``Exception`` included."""

from __future__ import annotations

import os
import signal
import time

import pytest

from assessment import stopping


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_passes_a_handler_of_exception(sig):
    caught = []
    with pytest.raises(stopping.RunStopped, match=f"stopped by {sig.name}"):
        with stopping.stoppable():
            try:  # as where a scenario's failure is kept as its result
                os.kill(os.getpid(), sig)
                time.sleep(5)  # the handler runs here, at once
            except Exception as exc:  # noqa: BLE001 - what the test is about
                caught.append(exc)
    assert caught == []


def test_the_time_limit_passes_a_handler_of_exception():
    with pytest.raises(stopping.RunStopped, match="time limit of 0.05 s"):
        with stopping.stoppable(0.05):
            try:
                time.sleep(5)
            except Exception:  # noqa: BLE001
                pytest.fail("the time limit was taken for an error")


def test_the_handlers_before_come_back():
    before = signal.getsignal(signal.SIGINT)
    with stopping.stoppable(1.0):
        assert signal.getsignal(signal.SIGINT) is not before
    assert signal.getsignal(signal.SIGINT) is before
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
