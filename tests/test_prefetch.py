"""Steps prepared one ahead in a second thread (tbsym.solve.engine.prefetch): the numbers of a run
without it, the system called in step order from one thread, failures raised at their step, and
no thread left behind when the caller stops early."""

from __future__ import annotations

import threading
import time
from contextlib import closing

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from tbsym.errors import InputError
from tbsym.solve.engine.engine import newmark
from tbsym.solve.engine.linear_system import CallbackSystem
from tbsym.solve.engine.prefetch import prefetch_pays, prepared_steps

from test_engine_decoupled import assert_same_pem, crossing_system, output_rows, train_bridge_pem_runs


def _run(system, t, outputs, prefetch, terms=None):
    history, observed = [], []

    def observe(step, _t, y, *extra):
        history.append(np.array(y, dtype=np.complex128))
        observed.append((step, extra[0] if extra else None, threading.current_thread()))

    result = newmark(system, t, outputs=outputs, observe_outputs=observe, output_terms=terms, prefetch=prefetch)
    return result, np.array(history), observed


def test_a_run_prepared_ahead_gives_the_numbers_of_one_without():
    precision_tolerance = 1e-12
    rng = np.random.default_rng(11)
    system, n = crossing_system(rng, ncols=5)
    t = np.linspace(0.0, 1.0, 301)
    outputs = output_rows(rng, n)
    plain, y_plain, _ = _run(system, t, outputs, prefetch=False)
    ahead, y_ahead, _ = _run(system, t, outputs, prefetch=True)
    assert ahead.n_factorisations == plain.n_factorisations
    for name in ("u", "v", "a"):
        reference = getattr(plain, name)
        assert np.max(np.abs(getattr(ahead, name) - reference)) <= precision_tolerance * np.max(np.abs(reference))
    assert np.max(np.abs(y_ahead - y_plain)) <= precision_tolerance * np.max(np.abs(y_plain))


def test_the_system_and_the_terms_are_called_in_step_order_from_one_thread_and_the_observer_from_the_caller():
    rng = np.random.default_rng(12)
    system, n = crossing_system(rng, ncols=2)
    calls = []  # (what, t, thread)

    def logged(name, function):
        def call(t):
            calls.append((name, t, threading.current_thread()))
            return function(t)
        return call

    logged_system = CallbackSystem(logged("matrices", system.matrices), logged("loads", system.loads), n_dof=n)
    t = np.linspace(0.0, 0.5, 51)
    _, _, observed = _run(logged_system, t, output_rows(rng, n), prefetch=True, terms=lambda step, time: (step, time))
    assert [step for step, _, _ in observed] == list(range(t.size))
    assert all(terms == (step, t[step]) for step, terms, _ in observed)  # each step its own terms
    assert {thread for _, _, thread in observed} == {threading.current_thread()}
    later = calls[2:]  # after the first step's two calls, all from the one preparing thread
    assert len({thread for _, _, thread in later}) == 1 and later[0][2] is not threading.current_thread()
    load_times = [time for name, time, _ in calls if name == "loads"]
    assert load_times == sorted(load_times) and load_times[-1] == t[-1]


def test_a_failure_of_the_preparation_is_raised_at_its_step_after_the_steps_before_it():
    rng = np.random.default_rng(13)
    system, n = crossing_system(rng, ncols=2)

    def loads(t):
        if t > 0.3:
            raise InputError(f"no loads at t = {t:.3g} s")
        return system.loads(t)

    failing = CallbackSystem(system.matrices, loads, n_dof=n)
    t = np.linspace(0.0, 0.5, 51)
    observed = []
    with pytest.raises(InputError, match="no loads at t = 0.31 s"):
        newmark(failing, t, outputs=output_rows(rng, n), prefetch=True,
                observe_outputs=lambda step, _t, y: observed.append(step))
    assert observed == list(range(31))  # t[31] = 0.31 s failed, every step before it was observed
    assert not [th for th in threading.enumerate() if th.name == "tbsym-prepare-steps"]


def test_a_caller_that_stops_early_leaves_no_thread_behind():
    with closing(prepared_steps(lambda step: step, range(1000), ahead=True)) as steps:
        for step in steps:
            if step == 3:
                break
    assert not [th for th in threading.enumerate() if th.name == "tbsym-prepare-steps"]
    rng = np.random.default_rng(14)
    system, n = crossing_system(rng, ncols=2)

    def stop(step, _t, y):
        if step == 5:
            raise RuntimeError("observer stopped")

    with pytest.raises(RuntimeError, match="observer stopped"):
        newmark(system, np.linspace(0.0, 0.5, 51), outputs=output_rows(rng, n), observe_outputs=stop, prefetch=True)
    assert not [th for th in threading.enumerate() if th.name == "tbsym-prepare-steps"]


def test_prefetch_does_not_pay_where_blas_runs_on_one_thread():
    with threadpool_limits(limits=1, user_api="blas"):
        assert not prefetch_pays()  # a Dask worker's BLAS is single-threaded


@pytest.mark.parametrize("sources", [["earthquake"], ["irregularity"]])
def test_the_train_bridge_pem_prepared_ahead_gives_the_numbers_of_one_without(small_case, sources):
    runs = train_bridge_pem_runs(small_case, sources, "double", {"in line": {"prefetch": False},
                                                                "ahead": {"prefetch": True}})
    assert_same_pem(runs["ahead"], runs["in line"], 1e-10)


def test_monte_carlo_prepared_ahead_gives_the_numbers_of_one_without(small_case, monkeypatch):
    from tbsym.solve.methods import montecarlo_chunks
    from tbsym.solve.methods.montecarlo import run_mc_case

    case = small_case("monte_carlo", analysis__precision="double")
    plan = montecarlo_chunks.plan_case(case)
    runs = {}
    for flag in (False, True):
        monkeypatch.setattr(montecarlo_chunks, "prefetch_pays", lambda flag=flag: flag)
        runs[flag] = run_mc_case(case, 6, seed=5, plan=plan)
    for name in ("variance", "mean", "sample_max"):
        reference = getattr(runs[False], name)
        assert np.max(np.abs(getattr(runs[True], name) - reference)) <= 1e-10 * np.max(np.abs(reference))


@pytest.fixture
def formed_by(monkeypatch):
    """The threads that formed the blocks of the runs in the test, in order."""
    from tbsym.solve.engine.step_preparation import StepPreparation

    threads = []
    form = StepPreparation.form

    def logged(self, *inputs):
        threads.append(threading.current_thread())
        return form(self, *inputs)

    monkeypatch.setattr(StepPreparation, "form", logged)
    return threads


def test_a_slow_preparation_leaves_the_blocks_to_the_waiting_product_with_the_same_numbers(formed_by):
    rng = np.random.default_rng(15)
    system, n = crossing_system(rng, ncols=3)

    def slow_loads(t):
        time.sleep(0.002)  # the system's part slower than the product: the product waits
        return system.loads(t)

    slow = CallbackSystem(system.matrices, slow_loads, n_dof=n)
    t = np.linspace(0.0, 1.0, 201)
    outputs = output_rows(rng, n)
    plain, y_plain, _ = _run(slow, t, outputs, prefetch=False)
    formed_by.clear()
    ahead, y_ahead, _ = _run(slow, t, outputs, prefetch=True)
    assert threading.current_thread() in formed_by  # the waiting product formed blocks itself
    assert ahead.n_factorisations == plain.n_factorisations
    assert np.max(np.abs(y_ahead - y_plain)) <= 1e-12 * np.max(np.abs(y_plain))
    assert np.max(np.abs(ahead.u - plain.u)) <= 1e-12 * np.max(np.abs(plain.u))


def test_a_busy_product_leaves_the_blocks_to_the_preparation(formed_by):
    rng = np.random.default_rng(17)
    system, n = crossing_system(rng, ncols=3)

    def busy(step, _t, y):
        time.sleep(0.004)  # the product's side slower than the preparation: it seldom waits

    t = np.linspace(0.0, 1.0, 201)
    newmark(system, t, outputs=output_rows(rng, n), observe_outputs=busy, prefetch=True)
    assert len(formed_by) > 20
    # at the start, and where the machine stalled the preparation, the product may form a few
    assert formed_by.count(threading.current_thread()) <= 0.1 * len(formed_by)


def test_the_caller_slack_is_a_running_average_of_its_waits():
    from tbsym.solve.engine.prefetch import CallerSlack

    slack = CallerSlack()
    for _ in range(40):
        slack.record(0.004)
    assert slack.per_step == pytest.approx(0.004, rel=1e-3)
    for _ in range(10):
        slack.record(0.0)
    assert slack.per_step < 0.004 * 0.8**10 * 1.01  # forgets a past wait within a few steps


def test_a_system_that_reuses_its_arrays_gets_the_numbers_of_a_run_in_line():
    # matrices and loads written into the same arrays at every call: what is prepared ahead (or
    # left to the product) must not be the array the next call overwrites
    rng = np.random.default_rng(16)
    system, n = crossing_system(rng, ncols=3)
    held = {"M": np.empty((n, n)), "C": np.empty((n, n)), "K": np.empty((n, n)), "F": np.empty((n, 3), complex)}

    def matrices(t):
        for name, value in zip("MCK", system.matrices(t)):
            held[name][...] = value  # at once, while the product may still form the step before
        time.sleep(0.001)  # slower than the product: the blocks are left to it
        return held["M"], held["C"], held["K"]

    def loads(t):
        held["F"][...] = system.loads(t)
        return held["F"]

    reusing = CallbackSystem(matrices, loads, n_dof=n)
    t = np.linspace(0.0, 1.0, 201)
    outputs = output_rows(rng, n)
    plain, y_plain, _ = _run(system, t, outputs, prefetch=False)
    ahead, y_ahead, _ = _run(reusing, t, outputs, prefetch=True)
    assert np.max(np.abs(y_ahead - y_plain)) <= 1e-12 * np.max(np.abs(y_plain))
    assert np.max(np.abs(ahead.u - plain.u)) <= 1e-12 * np.max(np.abs(plain.u))
