"""Work shared between this process and one forked child: each job is taken by whichever is free.

Why: drawing a result's figures is matplotlib's Python, one core's work (about 3 s of the
default ``tbsym run``), while the analysis before it used every core; on a machine with two
cores, a forked child draws figures while this process writes the result files and then draws
too. The jobs are claimed one at a time from a pipe holding their numbers (a read of one byte
from a pipe is atomic), so the two finish close together whatever each job costs.

What keeps it safe:

* the child is forked only on Linux (macOS system libraries are not safe to use in a forked
  child, which is why Python's multiprocessing spawns there), from the main thread, with more
  than one core; otherwise everything runs here, in order;
* the child ignores the terminal's interrupt (it reaches the whole process group): this process
  handles it, and on any exception of its own kills the child and waits for it;
* the child leaves with ``os._exit``: no exit handlers run there (the open files, the staging
  folder and their clean-up are this process's), and it stops between jobs once its parent is
  gone;
* a job that fails in the child fails the whole: its message comes back through a pipe and is
  raised here again, as :class:`~tbsym.errors.InputError` when it was one, else RuntimeError.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import warnings
from typing import Callable, Sequence

from tbsym.errors import InputError

__all__ = ["run_alongside", "can_fork"]

_MESSAGE_BYTES = 4000
_MOST_JOBS = 256  # job numbers are single bytes


def can_fork() -> bool:
    """Whether :func:`run_alongside` forks here: Linux, more than one core, called from the main
    thread."""
    return (sys.platform.startswith("linux") and hasattr(os, "fork") and (os.cpu_count() or 1) > 1
            and threading.current_thread() is threading.main_thread())


def run_alongside(jobs: Sequence[Callable[[], object]], own: Callable[[], object]) -> None:
    """Run ``own()`` here while a forked child takes ``jobs`` (callables without arguments) one
    after the other, this process taking the rest once ``own()`` is done; return when all are
    done. A failure of any is raised here (module notes); without a fork (:func:`can_fork`),
    ``own`` then the jobs run here in order."""
    if not jobs or not can_fork() or len(jobs) > _MOST_JOBS:
        own()
        for job in jobs:
            job()
        return
    claims, offers = os.pipe()
    os.write(offers, bytes(range(len(jobs))))
    os.close(offers)  # all numbers are in the pipe: an empty read means no job is left
    read_end, write_end = os.pipe()
    parent = os.getpid()
    with warnings.catch_warnings():
        # Python 3.12+ warns of a fork from a process with threads; the child runs none of the
        # threads' code (BLAS pools reset themselves at a fork) and leaves with os._exit
        warnings.simplefilter("ignore", DeprecationWarning)
        child = os.fork()
    if child == 0:  # pragma: no cover - runs in the child, reported through the pipe
        _child(jobs, claims, parent, read_end, write_end)
    os.close(write_end)
    try:
        own()
        for job in _claimed(jobs, claims):
            job()
        message = _read_all(read_end)
        _, status = os.waitpid(child, 0)
        child = None
    except BaseException:
        _stop(child)
        raise
    finally:
        os.close(read_end)
        os.close(claims)
    if status != 0:
        kind, _, text = message.partition(":")
        if kind == "InputError":
            raise InputError(text.strip())
        raise RuntimeError(text.strip() or f"the forked child that drew part of the work stopped (status {status})")


def _claimed(jobs, claims: int):
    """The jobs whose numbers this process reads from the pipe ``claims``, until it is empty."""
    while True:
        number = os.read(claims, 1)
        if not number:
            return
        yield jobs[number[0]]


def _child(jobs, claims: int, parent: int, read_end: int, write_end: int) -> None:  # pragma: no cover - see above
    status = 1
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        os.close(read_end)
        for job in _claimed(jobs, claims):
            if os.getppid() != parent:  # the parent is gone: nobody will publish the work
                status = 0
                break
            job()
        else:
            status = 0
    except BaseException as error:  # every failure goes back to the parent, none to the terminal
        try:
            os.write(write_end, f"{type(error).__name__}: {error}".encode("utf-8", "replace")[:_MESSAGE_BYTES])
        except BaseException:
            pass
    finally:
        os._exit(status)


def _read_all(fd: int) -> str:
    chunks = []
    while True:
        chunk = os.read(fd, 65536)
        if not chunk:
            return b"".join(chunks).decode("utf-8", "replace")
        chunks.append(chunk)


def _stop(child: int | None) -> None:
    if child is None:
        return
    try:
        os.kill(child, signal.SIGKILL)
    except ProcessLookupError:
        pass
    try:
        os.waitpid(child, 0)
    except ChildProcessError:
        pass
