"""One call run in a thread of its own while the caller goes on, its result (or its error) taken later.

Used where work that depends on nothing the caller does next can run beside it: a Monte Carlo
run's next block of sample reads (:mod:`tbsym.solve.excitation.samples`) and its steady-start
gains while the sample tables are built (:mod:`tbsym.solve.methods.montecarlo_chunks`). The call
must not share mutable state with what the caller does meanwhile.
"""

from __future__ import annotations

import os
import threading

__all__ = ["Background"]


class Background:
    """``function(*args)`` started in a daemon thread; :meth:`result` waits for it and returns
    its value or raises its exception."""

    def __init__(self, function, *args, name: str = "tbsym-background"):
        self._value = self._error = None
        self._done = False
        self._call = (function, args)
        self._process = os.getpid()
        self._thread = threading.Thread(target=self._run, args=(function, args), name=name, daemon=True)
        self._thread.start()

    def _run(self, function, args) -> None:
        try:
            self._value = function(*args)
        except BaseException as error:  # raised where the result is taken
            self._error = error
        self._done = True

    def result(self):
        """The call's value, once it has returned; its exception if it raised. In a child forked
        while the call ran, where its thread does not exist, the call is made again there."""
        self._thread.join()
        if not self._done and os.getpid() != self._process:
            self._run(*self._call)
        if self._error is not None:
            raise self._error
        return self._value
