"""Executing a sweep's case tasks: serially in-process, or on Dask distributed, Ctrl-C included.

On Dask: a LocalCluster of single-threaded worker processes, or a running scheduler.

Each pending case is one task (:func:`~tbsym.solve.study.sweep_tasks.run_case_task`). Without Dask
(ImportError), or with ``serial=True``, the same task runs in-process, one case after the
other; the numbers agree to rounding, not bit for bit: a worker's BLAS runs single-threaded and
may sum in another order (relative differences of order 1e-7 of an SD in single precision, 1e-13
in double; the tests compare serial and Dask sweeps to 1e-9 in double). On an interrupt (Ctrl-C) the pending tasks are cancelled and a
LocalCluster is shut down before the KeyboardInterrupt goes on; its workers never receive the
terminal's SIGINT themselves.

Dask is imported when a sweep runs on it.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import uuid
from typing import Callable

from tbsym.errors import InputError
from tbsym.solve.study.sweep_tasks import CaseOutcome, CaseTask, run_case_task

CONNECT_TIMEOUT_S = 5.0  # connecting to --scheduler; with the worker wait below, well under 10 s
WORKER_WAIT_S = 4.0  # an existing cluster must have a worker by then
WORKER_STOP_S = 1.0  # an interrupted sweep's own workers: time to stop before they are terminated


def choose_executor(scheduler: str | None, workers: int | None, serial: bool, n_tasks: int):
    """``(run(tasks, report), description)``: Dask when available and not ``serial``."""
    if serial:
        if scheduler is not None:
            raise InputError("--serial and --scheduler exclude each other")
        return _run_serial, "serial, in-process"
    try:
        import distributed  # noqa: F401
    except ImportError:
        if scheduler is not None:
            raise InputError(f"--scheduler {scheduler}: Dask is not installed; "
                             "pip install -e '.[distributed]' in the repository") from None
        return _run_serial, "serial, in-process (Dask not installed)"
    if scheduler is not None:
        client = _connect(scheduler)
        return _dask_runner(client, None), f"Dask scheduler {scheduler}"
    n_workers = min(workers or os.cpu_count() or 1, n_tasks)
    return _dask_runner(None, n_workers), f"Dask LocalCluster, {n_workers} worker process(es)"


def _run_serial(tasks: list[CaseTask], report: Callable[[CaseOutcome], None]) -> None:
    for task in tasks:
        report(run_case_task(task))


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


def _dask_runner(client, n_workers: int | None):
    def run(tasks: list[CaseTask], report: Callable[[CaseOutcome], None]) -> None:
        from distributed import Client, LocalCluster, as_completed

        cluster = None
        own = client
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
                        n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                        # the scheduler's HTTP server on a free port: the default 8787 of another
                        # Dask cluster on this machine would make it warn
                        scheduler_kwargs={"dashboard_address": ":0"}, silence_logs=logging.ERROR,
                    )
                    own = Client(cluster, set_as_default=False)
            token = uuid.uuid4().hex[:8]
            futures = {own.submit(run_case_task, task, key=f"tbsym-case-{task.name}-{token}", pure=False): task
                       for task in tasks}
            for future in as_completed(futures, loop=own.loop):
                task = futures[future]
                try:
                    outcome = future.result()
                except Exception as error:  # the worker died (KilledWorker) or the task was lost
                    outcome = CaseOutcome(task.name, task.label, math.nan,
                                          error=f"{type(error).__name__}: {str(error).splitlines()[0][:200]}")
                report(outcome)
        finally:
            # A second Ctrl-C must not cut the shutdown short: a cluster closed halfway leaves
            # worker processes and their semaphores behind.
            with _sigint_held():
                _shut_down(own, cluster, futures)

    return run


def _shut_down(client, cluster, futures: dict) -> None:
    """Close what :func:`_dask_runner` opened. An interrupted sweep's unfinished tasks are
    cancelled first, so that a shared scheduler does not go on with them, and the workers of our
    own cluster are stopped at once, their running cases with them."""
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
    """Close the nannies of ``cluster`` at once: a worker busy with a case is given
    WORKER_STOP_S instead of Dask's 5 s before it is terminated."""
    import asyncio

    await asyncio.gather(*(nanny.close(timeout=WORKER_STOP_S, reason="tbsym sweep interrupted")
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
