"""Running independent tasks serially in-process or on Dask distributed, Ctrl-C included.

The one executor of the sweeps' cases (:mod:`tbsym.solve.study.sweep_execution`) and of Monte
Carlo's chunks (:mod:`tbsym.solve.methods.montecarlo`): in the methods layer so that both the
methods and the studies above them may use it.

On Dask: a LocalCluster of single-threaded worker processes, or a running scheduler. Without
Dask (ImportError), or with ``serial=True``, the same tasks run in-process, one after the other;
the numbers agree to rounding, not bit for bit: a worker's BLAS runs single-threaded and may sum
in another order. On an interrupt (Ctrl-C) the pending tasks are cancelled and a LocalCluster is
shut down before the KeyboardInterrupt goes on; its workers never receive the terminal's SIGINT
themselves.

A task is ``function(task)`` with a picklable module-level ``function`` and a picklable
``task``; its result is reported to the caller as soon as it arrives, in any order
(:meth:`Executor.run`). Dask is imported when tasks run on it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import uuid
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from tbsym.errors import InputError
from tbsym.validation import check_integer

CONNECT_TIMEOUT_S = 5.0  # connecting to --scheduler; with the worker wait below, well under 10 s
WORKER_WAIT_S = 4.0  # an existing cluster must have a worker by then
WORKER_STOP_S = 1.0  # an interrupted run's own workers: time to stop before they are terminated
DISTRIBUTED_HINT = "pip install -e '.[distributed]' in the repository"


def check_execution_options(scheduler: str | None, workers: int | None, serial: bool) -> int | None:
    """InputError (one line naming the option) unless the options go together: ``workers`` an
    integer ≥ 1, and neither ``workers`` nor ``scheduler`` with ``serial``, nor ``workers`` with
    ``scheduler`` (a running cluster has its own). Returns ``workers``."""
    if workers is not None:
        workers = check_integer("--workers", workers, 1)
        if serial:
            raise InputError(f"--workers {workers} and --serial exclude each other: --workers sets the size of "
                             "a LocalCluster, --serial runs in this process without Dask")
        if scheduler is not None:
            raise InputError("--workers sets the size of a LocalCluster; with --scheduler the cluster has its own")
    if serial and scheduler is not None:
        raise InputError("--serial and --scheduler exclude each other")
    return workers


@dataclass
class Executor:
    """Where tasks run: ``description`` for the user ("serial, in-process", "Dask LocalCluster, 2
    worker process(es)", "Dask scheduler ADDRESS"), ``slots`` the tasks that can run at once."""

    description: str
    slots: int = 1
    client: Any = None  # a connected Client (--scheduler), else None
    n_workers: int | None = None  # the LocalCluster's size, None when serial or connected

    @property
    def serial(self) -> bool:
        return self.client is None and self.n_workers is None

    def run(self, function: Callable, tasks: Sequence, report: Callable, *, prefix: str = "tbsym-task",
            keys: Sequence[str] | None = None, on_error: Callable | None = None) -> None:
        """``report(task, function(task))`` for every task as its result arrives (serially: in
        order). A task that raises (or whose worker died): ``on_error(task, error)`` when given
        and the others go on, else the error is raised once the other tasks are cancelled.
        ``keys``: a name per task for the Dask dashboard (default ``prefix`` and the index)."""
        if self.serial:
            for task in tasks:
                try:
                    result = function(task)
                except Exception as error:
                    if on_error is None:
                        raise
                    on_error(task, error)
                else:
                    report(task, result)
            return
        _run_on_dask(self, function, tasks, report, prefix, keys, on_error)

    def close(self) -> None:
        """Close the connection to a scheduler that :meth:`run` did not get to use (it closes it
        itself when it runs); nothing otherwise."""
        if self.client is not None:
            with contextlib.suppress(Exception):
                self.client.close(timeout=2)


def requested_executor(scheduler: str | None, workers: int | None) -> Executor:
    """Serial in-process unless ``workers`` or ``scheduler`` asks for Dask (then
    :func:`choose_executor`, a chunk per worker at most): the rule of Monte Carlo runs, whose
    serial run is as fast as Dask up to the engine's widest chunk."""
    if workers is None and scheduler is None:
        return Executor("serial, in-process")
    return choose_executor(scheduler, workers, False, n_tasks=workers or 1 << 30)


def choose_executor(scheduler: str | None, workers: int | None, serial: bool, n_tasks: int) -> Executor:
    """Dask when available and not ``serial``: the scheduler at ``scheduler`` (connected now:
    InputError within about 10 s when it cannot be reached or has no workers), else a LocalCluster
    of ``workers`` single-threaded processes (default one per CPU, at most ``n_tasks``), started
    when tasks run. Serial in-process with ``serial`` or without Dask."""
    workers = check_execution_options(scheduler, workers, serial)
    if serial:
        return Executor("serial, in-process")
    try:
        import distributed  # noqa: F401
    except ImportError:
        if scheduler is not None:
            raise InputError(f"--scheduler {scheduler}: Dask is not installed; {DISTRIBUTED_HINT}") from None
        return Executor("serial, in-process (Dask not installed)")
    if scheduler is not None:
        client = _connect(scheduler)
        try:
            slots = max(1, sum(client.nthreads().values()))
        except Exception:  # a scheduler that cannot say: one at a time is still correct
            slots = 1
        return Executor(f"Dask scheduler {scheduler}", slots, client=client)
    n_workers = max(1, min(workers or os.cpu_count() or 1, n_tasks))
    return Executor(f"Dask LocalCluster, {n_workers} worker process(es)", n_workers, n_workers=n_workers)


def _connect(address: str):
    """A Client of the scheduler at ``address`` with a worker; InputError within about 10 s
    when it cannot be reached or has no workers. A TCP/TLS address is probed with a plain socket
    first, so that an unreachable one never leaves a half-made Client behind."""
    from distributed import Client
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme == "tcp":
            host, port = parse_host_port(location, 8786)
    except ValueError as error:
        raise InputError(f"--scheduler {address}: not a scheduler address ({error}); "
                         "expected e.g. tcp://host:8786") from None
    if scheme == "tcp":
        address = f"tcp://{location}" if ":" in location.rsplit("]", 1)[-1] else f"tcp://{location}:{port}"
        _probe(address, host, port)
    try:
        client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
    except Exception as error:  # OSError (timeout, refused), or a peer that is not a scheduler
        raise InputError(f"--scheduler {address}: cannot connect to a Dask scheduler within "
                         f"{CONNECT_TIMEOUT_S:g} s ({type(error).__name__}: "
                         f"{str(error).splitlines()[0][:160] if str(error) else 'no message'})") from None
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except Exception:
        with contextlib.suppress(Exception):
            client.close(timeout=2)
        raise InputError(f"--scheduler {address}: the scheduler has no workers (none joined within "
                         f"{WORKER_WAIT_S:g} s); start `dask worker {address}`") from None
    return client


def _probe(address: str, host: str, port: int) -> None:
    """InputError unless a Dask scheduler answers at the TCP ``address`` within
    CONNECT_TIMEOUT_S. A bare comm (no Client) asks for its identity, in a thread with an overall
    timeout (name resolution included): a refused, silent or foreign peer never leaves a
    half-made Client behind, whose finaliser would wait another 10 s."""
    import asyncio
    import socket
    from concurrent.futures import ThreadPoolExecutor
    from concurrent.futures import TimeoutError as Timeout

    from distributed.comm import connect

    async def identity():
        comm = await connect(address, timeout=CONNECT_TIMEOUT_S)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await asyncio.wait_for(comm.read(), CONNECT_TIMEOUT_S)
        finally:
            comm.abort()

    def probe():
        # A refusal is final: say so at once rather than let Dask retry until its timeout.
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
        return asyncio.run(identity())

    pool = ThreadPoolExecutor(max_workers=1)
    try:
        reply = pool.submit(probe).result(timeout=CONNECT_TIMEOUT_S + 1.0)
    except Timeout:
        raise InputError(f"--scheduler {address}: no answer within {CONNECT_TIMEOUT_S:g} s; "
                         "is a Dask scheduler running there?") from None
    except Exception as error:  # OSError (refused, unknown host, timed out), or a foreign peer's bytes
        reason = (str(error).splitlines() or [""])[0][:160] or type(error).__name__
        if isinstance(error, (OSError, asyncio.TimeoutError)):
            raise InputError(f"--scheduler {address}: cannot connect to a Dask scheduler ({reason})") from None
        raise InputError(f"--scheduler {address}: the peer does not speak Dask's protocol, not a scheduler "
                         f"({type(error).__name__}: {reason})") from None
    finally:
        pool.shutdown(wait=False)
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise InputError(f"--scheduler {address}: the peer is not a Dask scheduler "
                         f"(it says it is {reply.get('type') if isinstance(reply, dict) else type(reply).__name__})")


def _run_on_dask(executor: Executor, function, tasks, report, prefix, keys, on_error) -> None:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    own = executor.client
    futures: dict = {}
    try:
        if own is None:
            # Started with SIGINT held: a Ctrl-C meanwhile would leave a half-started cluster
            # for Dask's exit hook to trip over, so it is acted on once the cluster stands. The
            # cluster's threads, and so its worker processes, inherit the blocked SIGINT: a
            # Ctrl-C at the terminal reaches this process alone, which shuts the cluster down.
            # The resource tracker unblocks SIGINT in the thread that starts it: started here,
            # it is not started again in Dask's loop thread.
            from multiprocessing import resource_tracker

            resource_tracker.ensure_running()
            with _sigint_held():
                cluster = LocalCluster(
                    n_workers=executor.n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                    # the scheduler's HTTP server on a free port: the default 8787 of another
                    # Dask cluster on this machine would make it warn
                    scheduler_kwargs={"dashboard_address": ":0"}, silence_logs=logging.ERROR,
                )
                own = Client(cluster, set_as_default=False)
        token = uuid.uuid4().hex[:8]
        names = keys if keys is not None else [f"{prefix}-{index}" for index in range(len(tasks))]
        futures = {own.submit(function, task, key=f"{name}-{token}", pure=False): task
                   for name, task in zip(names, tasks)}
        for future in as_completed(futures, loop=own.loop):
            task = futures[future]
            try:
                result = future.result()
            except Exception as error:  # the task raised, its worker died (KilledWorker) or it was lost
                if on_error is None:
                    raise
                on_error(task, error)
            else:
                report(task, result)
    finally:
        # A second Ctrl-C must not cut the shutdown short: a cluster closed halfway leaves
        # worker processes and their semaphores behind.
        with _sigint_held():
            _shut_down(own, cluster, futures)


def _shut_down(client, cluster, futures: dict) -> None:
    """Close what :func:`_run_on_dask` opened. An interrupted run's unfinished tasks are
    cancelled first, so that a shared scheduler does not go on with them, and the workers of our
    own cluster are stopped at once, their running tasks with them."""
    unfinished = [future for future in futures if not future.done()]
    if client is not None:
        if unfinished:
            with contextlib.suppress(Exception):
                client.cancel(unfinished, force=True)
        with contextlib.suppress(Exception):
            client.close(timeout=10)
    if cluster is not None:
        with contextlib.suppress(Exception):
            if unfinished:
                cluster.sync(_stop_workers, cluster)
            cluster.close(timeout=10)


async def _stop_workers(cluster) -> None:
    """Close the nannies of ``cluster`` at once: a worker busy with a task is given
    WORKER_STOP_S instead of Dask's 5 s before it is terminated."""
    import asyncio

    await asyncio.gather(*(nanny.close(timeout=WORKER_STOP_S, reason="tbsym run interrupted")
                           for nanny in list(cluster.workers.values())), return_exceptions=True)


@contextlib.contextmanager
def _sigint_held():
    """Run the block with SIGINT blocked in this thread (threads and processes started in it
    inherit the mask) and caught, then deliver a SIGINT that came meanwhile as if it came now.
    Only the main thread receives Python's signals; elsewhere the block runs as it is."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is None:
        yield  # None: a handler not set from Python, which could not be put back
        return
    came: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: came.append(number))
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a blocked SIGINT is delivered here, to the catcher
        signal.signal(signal.SIGINT, previous)
    if came:
        signal.raise_signal(signal.SIGINT)  # with the previous handler: KeyboardInterrupt by default
