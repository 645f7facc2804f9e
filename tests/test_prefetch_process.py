"""Steps prepared ahead in a forked child process (tbsym.solve.engine.prefetch_process): the system
called there and not here, failures and warnings raised here at their step, no child left behind,
and where newmark forks at all."""

from __future__ import annotations

import glob
import os
import threading
import time
import warnings

import numpy as np
import pytest

from tbsym.errors import InputError
from tbsym.solve.engine.engine import FORKED_MIN_STEPS, newmark, prefetch_mode
from tbsym.solve.engine.linear_system import CallbackSystem
from tbsym.solve.engine.prefetch_process import ForkedSteps, shared_arrays
from tbsym.solve.io.background import Background

from test_engine_decoupled import crossing_system, output_rows

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork on this platform")


def _children() -> set[int]:
    """The processes this one has forked and not yet waited for."""
    found = set()
    for path in glob.glob(f"/proc/{os.getpid()}/task/*/children"):
        with open(path) as listing:
            found.update(int(pid) for pid in listing.read().split())
    return found


@pytest.fixture
def no_child_left():
    """Asserts after the test that it left no child process (other tests' own may live on)."""
    before = _children()
    yield
    assert _children() <= before


def test_the_system_is_called_in_the_child_in_step_order_and_the_observer_here(no_child_left):
    rng = np.random.default_rng(21)
    system, n = crossing_system(rng, ncols=2)
    t = np.linspace(0.0, 0.5, 51)
    callers = shared_arrays(1, (t.size, 2), np.float64)[0]  # per step: the calling process, the order of the call
    order = [0]

    def loads(time_now):
        step = int(round(time_now / (t[1] - t[0])))
        order[0] += 1
        callers[step] = os.getpid(), order[0]
        return system.loads(time_now)

    logged = CallbackSystem(system.matrices, loads, n_dof=n)
    observed = []
    newmark(logged, t, outputs=output_rows(rng, n), prefetch="process",
            observe_outputs=lambda step, _t, y: observed.append((step, os.getpid())))
    assert observed == [(step, os.getpid()) for step in range(t.size)]
    child = callers[2:, 0]
    assert len(set(child)) == 1 and child[0] != os.getpid()  # after the first steps, all in one child
    assert np.all(np.diff(callers[1:, 1]) > 0)  # in step order


def test_a_failure_in_the_child_is_raised_here_at_its_step_after_the_steps_before_it(no_child_left):
    rng = np.random.default_rng(22)
    system, n = crossing_system(rng, ncols=2)

    def loads(t):
        if t > 0.3:
            raise InputError(f"no loads at t = {t:.3g} s")
        return system.loads(t)

    failing = CallbackSystem(system.matrices, loads, n_dof=n)
    observed = []
    with pytest.raises(InputError, match="no loads at t = 0.31 s"):
        newmark(failing, np.linspace(0.0, 0.5, 51), outputs=output_rows(rng, n), prefetch="process",
                observe_outputs=lambda step, _t, y: observed.append(step))
    assert observed == list(range(31))


def test_an_error_that_does_not_pickle_comes_back_as_a_runtime_error_with_its_text(no_child_left):
    class Unpicklable(Exception):
        def __init__(self, value, extra):
            super().__init__(f"bad value {value}")

    def prepare(step):
        if step == 3:
            raise Unpicklable(7, object())
        return (step,)

    with ForkedSteps(prepare, range(10), []) as steps:
        got = []
        with pytest.raises(RuntimeError, match="Unpicklable: bad value 7"):
            for (step,) in steps:
                got.append(step)
    assert got == [0, 1, 2]


def test_a_warning_in_the_child_is_raised_here(no_child_left):
    rng = np.random.default_rng(23)
    system, n = crossing_system(rng, ncols=2)

    def loads(t):
        if abs(t - 0.2) < 1e-9:
            warnings.warn("the loads extrapolate at t = 0.2 s", UserWarning)
        return system.loads(t)

    warning = CallbackSystem(system.matrices, loads, n_dof=n)
    with pytest.warns(UserWarning, match="extrapolate at t = 0.2 s"):
        newmark(warning, np.linspace(0.0, 0.5, 51), outputs=output_rows(rng, n), prefetch="process",
                observe_outputs=lambda step, _t, y: None)


def test_a_caller_that_stops_early_leaves_no_child_behind(no_child_left):
    with ForkedSteps(lambda step: (step,), range(10**6), []) as steps:
        for (step,) in steps:
            if step == 3:
                break
    rng = np.random.default_rng(24)
    system, n = crossing_system(rng, ncols=2)

    def stop(step, _t, y):
        if step == 5:
            raise RuntimeError("observer stopped")

    with pytest.raises(RuntimeError, match="observer stopped"):
        newmark(system, np.linspace(0.0, 0.5, 51), outputs=output_rows(rng, n), observe_outputs=stop,
                prefetch="process")


def test_a_child_that_dies_is_reported_with_its_signal(no_child_left):
    def prepare(step):
        if step == 2:
            os.kill(os.getpid(), 9)
        return (step,)

    with ForkedSteps(prepare, range(10), []) as steps:
        with pytest.raises(RuntimeError, match="stopped \\(signal 9\\)"):
            for _ in steps:
                pass


def test_shared_arrays_are_written_by_the_child_only_once_the_caller_is_done_with_them(no_child_left):
    shared = shared_arrays(3, (4,), np.float64)

    def prepare(step):
        buffer = shared[step % 3]
        buffer[:] = step
        return step, buffer

    seen = []
    with ForkedSteps(prepare, range(40), shared) as steps:
        for step, buffer in steps:
            time.sleep(0.001)  # the child gets ahead, as far as the free buffers let it
            seen.append(bool(np.all(buffer == step)))
    assert all(seen)


def test_a_final_report_of_the_child_reaches_the_caller(no_child_left):
    count = [0]

    def prepare(step):
        count[0] += 1
        return (step,)

    steps = ForkedSteps(prepare, range(7), [], final=lambda: count[0] * 10)
    with steps:
        assert [step for (step,) in steps] == list(range(7))
    assert steps.final == 70 and count[0] == 0  # counted in the child, not here


def test_where_newmark_prepares_the_steps():
    assert prefetch_mode(False, 1000) is None
    assert prefetch_mode(True, 2) is None  # one step: nothing to prepare ahead
    assert prefetch_mode("thread", 1000) == "thread"
    assert prefetch_mode(True, FORKED_MIN_STEPS) == "thread"  # too short to pay for a fork
    assert prefetch_mode(True, FORKED_MIN_STEPS + 1) == "process"
    assert prefetch_mode("process", 10) == "process"
    elsewhere = []
    worker = threading.Thread(target=lambda: elsewhere.append(prefetch_mode("process", 1000)))
    worker.start()
    worker.join()
    assert elsewhere == ["thread"]  # never a fork from a thread other than the main one
    with pytest.raises(ValueError, match="prefetch = 'fork'"):
        prefetch_mode("fork", 1000)


def test_a_background_call_still_running_at_a_fork_is_made_again_in_the_child(no_child_left):
    started = threading.Event()

    def slow():
        started.set()
        time.sleep(0.3)
        return 42

    pending = Background(slow)
    started.wait()
    read_end, write_end = os.pipe()
    child = os.fork()
    if child == 0:  # pragma: no cover - reported through the pipe
        try:
            os.write(write_end, str(pending.result()).encode())
        finally:
            os._exit(0)
    os.close(write_end)
    reply = os.read(read_end, 100)
    os.close(read_end)
    os.waitpid(child, 0)
    assert reply == b"42"  # not None: the thread the child would have waited for is not there
    assert pending.result() == 42
