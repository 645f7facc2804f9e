"""Steps prepared ahead in a forked child process while this process works on the ones before.

Why: the part of a step that depends on its time alone (loads, coupled matrices, blocks, output
rows) is thousands of small numpy calls, each holding the interpreter's lock. Prepared in a second
*thread* (:func:`~tbsym.solve.engine.prefetch.prepared_steps`), it can only overlap the product's
large BLAS calls, which release the lock; everything else of the two threads runs one after the
other (measured on two cores: two threads of small numpy calls took 0.77 s of wall time for work
that takes 0.37 s in one, while two processes took 0.37 s each, side by side). In a forked child
the preparation runs beside the whole of the caller's work.

How:

* the child is a fork of this process at the start of the loop, so it holds the system, the
  sources and the preparation as they are; it calls ``prepare(step)`` for the steps in order and
  sends each result back through a pipe (:mod:`multiprocessing.connection`, pickled);
* arrays of a step that are one of the ``shared`` arrays (the rotating load buffers, in memory
  mapped shared by both processes, :func:`shared_arrays`) are sent as their index, not copied:
  the child writes a step into the buffer of the step ``len(shared)`` before only once this
  process has asked for the step after that one (a token per step through a second pipe), so a
  step's shared arrays stay valid until the caller asks for the next step;
* warnings raised in the child are raised again here, at the step they belong to; an exception
  is raised here at the step it was raised for, after the steps before it (its own type when it
  pickles, else RuntimeError with its text);
* the child ignores the terminal's interrupt (this process handles it), leaves with
  ``os._exit`` (no exit handlers of this process run twice) and stops when this process closes
  its pipes; closing the generator early kills it.

What the child changes in its copy of the preparation is lost: ``final()``, called in the child
after the last step, returns what this process needs of it (its result is the generator's
:attr:`ForkedSteps.final`).

Forked only on Linux, from the main thread (:func:`can_fork_steps`), as the figures' fork of
:mod:`tbsym.solve.io.forked`.
"""

from __future__ import annotations

import mmap
import os
import pickle
import signal
import sys
import threading
import warnings
from multiprocessing.connection import Pipe
from typing import Callable, Iterable, Sequence

import numpy as np

__all__ = ["ForkedSteps", "can_fork_steps", "shared_arrays"]

_F_SETPIPE_SZ = 1031  # fcntl: a pipe that holds a few steps' results, so the child rarely waits to write
_PIPE_BYTES = 1 << 20


def can_fork_steps() -> bool:
    """Whether steps may be prepared in a forked child here: Linux, called from the main thread
    (a fork from another thread of a threaded server, such as a Dask worker, is not)."""
    return (sys.platform.startswith("linux") and hasattr(os, "fork")
            and threading.current_thread() is threading.main_thread())


def shared_arrays(count: int, shape: tuple, dtype) -> list[np.ndarray]:
    """``count`` zeroed arrays of ``shape`` and ``dtype`` in anonymous memory shared with the
    children forked after this call."""
    dtype = np.dtype(dtype)
    each = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    memory = mmap.mmap(-1, max(count * each, 1))  # MAP_SHARED | MAP_ANONYMOUS
    block = np.frombuffer(memory, dtype=dtype, count=count * (each // dtype.itemsize))
    return list(block.reshape((count, *shape)))


class _Shared:
    """A reference to one of the shared arrays in a step's result."""

    __slots__ = ("index",)

    def __init__(self, index: int):
        self.index = index


class ForkedSteps:
    """``prepare(step)`` for every step, in order, computed in a forked child (module notes);
    iterate to get them. ``slack`` (a :class:`~tbsym.solve.engine.prefetch.CallerSlack` in shared
    memory, optional) is told how long the caller waits for each step. Use as a context manager,
    or call :meth:`close`, so that the child is stopped when the caller leaves early."""

    def __init__(self, prepare: Callable, steps: Iterable, shared: Sequence[np.ndarray], slack=None,
                 final: Callable[[], object] | None = None):
        self.final = None
        self._shared = list(shared)
        self._slack = slack
        self._steps = list(steps)
        self._received, sent = Pipe(duplex=False)
        tokens_read, self._tokens = os.pipe()
        try:
            import fcntl

            fcntl.fcntl(sent.fileno(), _F_SETPIPE_SZ, _PIPE_BYTES)
        except OSError:  # a smaller pipe only makes the child wait for this process more often
            pass
        os.write(self._tokens, b"\0" * max(len(self._shared), 1))
        with warnings.catch_warnings():
            # Python 3.12+ warns of a fork from a process with threads; the child runs none of
            # their code (BLAS pools reset themselves at a fork) and leaves with os._exit
            warnings.simplefilter("ignore", DeprecationWarning)
            self._child = os.fork()
        if self._child == 0:  # pragma: no cover - runs in the child, reported through the pipe
            self._received.close()
            os.close(self._tokens)
            _child(prepare, self._steps, self._shared, tokens_read, sent, final)
        sent.close()
        os.close(tokens_read)

    def __iter__(self):
        try:
            for index in range(len(self._steps)):
                if index:
                    self._release()
                kind, payload, caught = self._receive()
                for message, category, filename, lineno in caught:
                    warnings.warn_explicit(message, category, filename, lineno)
                if kind == "failed":
                    raise payload
                yield tuple(self._shared[part.index] if isinstance(part, _Shared) else part for part in payload)
            kind, payload, _ = self._receive()
            if kind == "failed":
                raise payload
            self.final = payload
            self._wait()
        finally:
            self.close()

    def _release(self) -> None:
        """The step before is done with: its buffers are the child's again."""
        try:
            os.write(self._tokens, b"\0")
        except BrokenPipeError:  # the child has stopped: what it sent last says why
            pass

    def _receive(self):
        if self._slack is None:
            return self._take()
        import time

        asked = time.perf_counter()
        if not self._received.poll():
            self._slack.waiting.set()
        try:
            return self._take()
        finally:
            self._slack.waiting.clear()
            self._slack.record(time.perf_counter() - asked)

    def _take(self):
        try:
            return self._received.recv()
        except EOFError:
            status = self._wait()
            raise RuntimeError(f"the process that prepared the steps ahead stopped ({_status_text(status)})") from None

    def _wait(self) -> int:
        child, self._child = self._child, None
        if not child:
            return 0
        _, status = os.waitpid(child, 0)
        return status

    def close(self) -> None:
        """Stop the child if it still runs, and close the pipes."""
        if self._child:
            try:
                os.kill(self._child, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self._wait()
        if self._tokens is not None:
            os.close(self._tokens)
            self._tokens = None
            self._received.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _status_text(status: int) -> str:
    if os.WIFSIGNALED(status):
        return f"signal {os.WTERMSIG(status)}"
    return f"exit status {os.waitstatus_to_exitcode(status)}"


def _child(prepare, steps, shared, tokens: int, sent, final) -> None:  # pragma: no cover - see above
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        for step in steps:
            if not os.read(tokens, 1):  # this process is gone or has stopped listening
                return
            with warnings.catch_warnings(record=True) as caught:
                item = prepare(step)
            parts = tuple(_reference(part, shared) for part in item)
            sent.send(("step", parts, [(str(w.message), w.category, w.filename, w.lineno) for w in caught]))
        sent.send(("done", None if final is None else final(), []))
    except BaseException as error:  # raised in the parent at the step it belongs to
        try:
            sent.send(("failed", _picklable(error), []))
        except BaseException:
            pass
    finally:
        os._exit(0)


def _reference(part, shared):
    for index, array in enumerate(shared):
        if part is array:
            return _Shared(index)
    return part


def _picklable(error: BaseException) -> BaseException:
    try:
        return pickle.loads(pickle.dumps(error))
    except Exception:
        return RuntimeError(f"{type(error).__name__}: {error}")
