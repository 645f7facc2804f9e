"""Steps prepared one ahead, in a second thread, while the caller works on the one before.

Why: most of a step of the train–bridge engine depends on the time alone: the loads, the coupled
matrices, the output rows, the blocks formed from them. Only the product with the state and what
follows it (the predictors, the observers' sums) depend on the step before. Run one after the
other, the part that depends on the time alone leaves the second core idle: it is many small
numpy calls, while only the product is spread over both cores by BLAS. Prepared one step ahead
in a second thread, it runs on one core while the product runs on the other, each with BLAS on
one thread (two callers each asking OpenBLAS for both cores wait for each other's threads:
measured, 5.6 ms of work one after the other took 11.2 ms side by side that way, 7.2 ms with
BLAS on one thread each).

The contract for the preparation: it is called for the steps in order, from one thread (the
second one when ahead), so that whatever it calls (the system's loads and matrices, the output
rows, the observers' terms that depend on the time alone) sees the same sequence of calls as in
a run without it; what it returns must stay valid until the caller asks for the step after next
(the caller holds one step, the queue one, the preparation forms a third).
"""

from __future__ import annotations

import os
import queue
import threading
import time
from contextlib import contextmanager
from typing import Callable, Iterable, Iterator

__all__ = ["PREPARED_AHEAD", "CallerSlack", "prefetch_pays", "prepared_steps", "single_threaded_blas"]

#: Steps that exist at once while prepared ahead: the caller's, the queued one, the one in
#: preparation (a preparation that reuses buffers rotates through this many).
PREPARED_AHEAD = 3

_DONE = object()


def prefetch_pays() -> bool:
    """True when this process may run on two or more cores and its BLAS is allowed more than one
    thread: a Dask worker (BLAS on one thread) or a process pinned to one core gets False."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    if cores < 2:
        return False
    from threadpoolctl import threadpool_info

    blas = [pool["num_threads"] for pool in threadpool_info() if pool.get("user_api") == "blas"]
    return bool(blas) and min(blas) >= 2


@contextmanager
def single_threaded_blas():
    """BLAS on one thread in this process for the duration of the block (module notes)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


class _Failed:
    def __init__(self, error: BaseException):
        self.error = error


class CallerSlack:
    """How much time the caller of :func:`prepared_steps` has to spare: whether it waits for a
    step now (:attr:`waiting`) and its wait per step lately (:attr:`per_step`, s; an exponential
    average over about the last five steps), so that a preparation slower than the caller can
    leave part of its work to it for as long as the caller has the time."""

    def __init__(self):
        self.waiting = threading.Event()
        self.per_step = 0.0

    def record(self, waited: float) -> None:
        """The caller waited ``waited`` seconds for its last step."""
        self.per_step += 0.2 * (waited - self.per_step)


def prepared_steps(prepare: Callable, steps: Iterable, ahead: bool,
                   slack: CallerSlack | None = None) -> Iterator:
    """``prepare(step)`` for every step, in order; with ``ahead``, each formed in a second thread
    while the caller works on the one before (module notes). An exception of ``prepare`` is raised
    to the caller at the step it failed on, after the steps before it. Close the generator
    (``contextlib.closing``) so that the second thread stops when the caller leaves early.
    ``slack``: told how long the caller waits for each step."""
    if not ahead:
        for step in steps:
            yield prepare(step)
        return
    ready: queue.Queue = queue.Queue(maxsize=1)
    stop = threading.Event()

    def hand_over(item) -> bool:
        while not stop.is_set():
            try:
                ready.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        try:
            for step in steps:
                if not hand_over(prepare(step)):
                    return
            hand_over(_DONE)
        except BaseException as error:  # raised to the caller at this step
            hand_over(_Failed(error))

    worker = threading.Thread(target=work, name="tbsym-prepare-steps", daemon=True)
    worker.start()
    try:
        while True:
            if slack is None:
                item = ready.get()
            else:
                asked = time.perf_counter()
                if ready.empty():
                    slack.waiting.set()
                item = ready.get()
                slack.waiting.clear()
                slack.record(time.perf_counter() - asked)
            if item is _DONE:
                return
            if isinstance(item, _Failed):
                raise item.error
            yield item
    finally:
        stop.set()
        worker.join()
