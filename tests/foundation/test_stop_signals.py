"""The stop signals as one exception with the shell's exit codes; a deferred stop notes the first signal,
raises a second at once, and nested deferred stops share what they noted; every handler comes back after."""

from __future__ import annotations

import os
import signal

import pytest

from quadcal.stop_signals import STOP_SIGNALS, DeferredStop, StopSignal, raising_handlers, signal_of


def _send(signum: int) -> None:
    os.kill(os.getpid(), signum)  # CPython runs the handler before the next bytecode of this thread


def test_exit_codes_are_128_plus_the_signal_number() -> None:
    assert [StopSignal(s).exit_code for s in STOP_SIGNALS] == [130, 143, 129]
    assert [StopSignal(s).name for s in STOP_SIGNALS] == ["SIGINT", "SIGTERM", "SIGHUP"]
    assert isinstance(StopSignal(signal.SIGTERM), KeyboardInterrupt)
    assert signal_of(KeyboardInterrupt()) == signal.SIGINT and signal_of(StopSignal(signal.SIGHUP)) == 1


@pytest.mark.parametrize("signum", STOP_SIGNALS, ids=lambda s: s.name)
def test_raising_handlers_turn_each_signal_into_stop_signal_and_are_undone(signum: int) -> None:
    before = [signal.getsignal(s) for s in STOP_SIGNALS]
    with raising_handlers(), pytest.raises(StopSignal) as info:
        _send(signum)
    assert info.value.signum == signum
    assert [signal.getsignal(s) for s in STOP_SIGNALS] == before


def test_a_deferred_stop_notes_the_first_signal_and_raises_a_second_at_once() -> None:
    with raising_handlers(), DeferredStop() as stop:
        stop.check()  # nothing noted: no exception
        _send(signal.SIGTERM)
        assert stop.signum == signal.SIGTERM
        with pytest.raises(StopSignal) as second:
            _send(signal.SIGINT)
        assert second.value.signum == signal.SIGINT
        with pytest.raises(StopSignal) as checked:
            stop.check()
        assert checked.value.signum == signal.SIGTERM


def test_nested_deferred_stops_share_what_they_noted() -> None:
    with raising_handlers():
        with DeferredStop() as outer:
            _send(signal.SIGHUP)  # e.g. while the backend opens
            with DeferredStop() as inner:
                assert inner.signum == signal.SIGHUP
        assert outer.signum == signal.SIGHUP
        with DeferredStop() as outer:
            with DeferredStop() as inner:
                _send(signal.SIGTERM)  # in the run's loop
            assert inner.signum == outer.signum == signal.SIGTERM
