"""The local executor's Ctrl-C handling (opengraspgen.executors); the label stage's end-to-end
interrupt tests are in tests/test_label.py."""

import os
import signal
import threading

import pytest

from opengraspgen.executors import _sigint_deferred, run_tasks


def _square(x: int) -> int:
    return x * x


def test_a_ctrl_c_while_the_pool_starts_is_held_then_raised_once_it_is_up():
    reached_end_of_block = False
    with pytest.raises(KeyboardInterrupt), _sigint_deferred():
        os.kill(os.getpid(), signal.SIGINT)  # the handler runs at the next bytecode
        reached_end_of_block = True
    assert reached_end_of_block, "the Ctrl-C interrupted the pool's start-up"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_without_a_ctrl_c_nothing_is_raised_and_the_handler_is_restored():
    with _sigint_deferred():
        pass
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_outside_the_main_thread_or_with_sigint_ignored_nothing_is_deferred():
    seen = []

    def in_thread():
        with _sigint_deferred():
            seen.append(signal.getsignal(signal.SIGINT))

    t = threading.Thread(target=in_thread)
    t.start()
    t.join()
    assert seen == [signal.default_int_handler]
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with _sigint_deferred():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_the_local_pool_returns_every_result():
    out = dict(run_tasks(_square, range(5), "local", workers=2, progress=False))
    assert out == {i: i * i for i in range(5)}
