"""Work shared with a forked child (tbsym.solve.io.forked): the jobs land, each once, its failures
are raised in the parent, an interrupt of the parent stops the child (tests/test_figures.py:
figures drawn in two processes are the bytes of figures drawn in one)."""

from __future__ import annotations

import os
import time

import pytest

from tbsym.errors import InputError
from tbsym.solve.io import forked

pytestmark = pytest.mark.skipif(not forked.can_fork(), reason="needs os.fork and two cores")


def test_the_child_does_jobs_while_the_parent_does_its_own(tmp_path):
    order = []
    forked.run_alongside([lambda: (tmp_path / "a").write_text("child"), lambda: (tmp_path / "b").write_text("too")],
                         lambda: order.append(os.getpid()))
    assert order == [os.getpid()]  # the parent's own work ran here
    assert (tmp_path / "a").read_text() == "child" and (tmp_path / "b").read_text() == "too"


def test_each_job_is_done_once_by_whichever_process_is_free(tmp_path):
    def job(k):
        def draw():
            time.sleep(0.2)
            (tmp_path / f"job{k}").write_text(str(os.getpid()))
        return draw

    def own():  # the parent is busy for about two jobs, then takes its share of the rest
        time.sleep(0.35)
        (tmp_path / "own").write_text(str(os.getpid()))

    forked.run_alongside([job(k) for k in range(8)], own)
    takers = [int((tmp_path / f"job{k}").read_text()) for k in range(8)]
    assert int((tmp_path / "own").read_text()) == os.getpid()
    assert 1 <= takers.count(os.getpid()) <= 4 and len(set(takers)) == 2  # both took jobs


@pytest.mark.parametrize("error", [RuntimeError("figure step failed"), InputError("figure outputs ['x']: not outputs")])
def test_a_failure_in_the_child_is_raised_in_the_parent_with_its_message(tmp_path, error):
    def fail():
        raise error

    with pytest.raises(type(error), match=str(error).split(":")[0].replace("[", r"\[")):
        forked.run_alongside([fail], lambda: None)


def test_an_interrupt_of_the_parent_stops_the_child(tmp_path):
    pid_file, late = tmp_path / "pid", tmp_path / "late"

    def slow():
        pid_file.write_text(str(os.getpid()))
        time.sleep(20)
        late.write_text("drawn after the interrupt")

    def interrupted():
        deadline = time.monotonic() + 10
        while not (pid_file.exists() and pid_file.read_text()) and time.monotonic() < deadline:
            time.sleep(0.01)  # the file exists before its number is written
        raise KeyboardInterrupt

    started = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        forked.run_alongside([slow], interrupted)
    assert time.monotonic() - started < 10
    child = int(pid_file.read_text())
    with pytest.raises(ProcessLookupError):  # killed and reaped
        os.kill(child, 0)
    assert not late.exists()
