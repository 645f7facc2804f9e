"""Monte Carlo chunks as tasks: on a Dask LocalCluster the numbers of a serial run, a killed run
resumed from its checkpoints with the numbers of an uninterrupted one, and the options of
`tbsym mc` for where the chunks run.

The small Monte Carlo case of tests/conftest.py (two vehicles, both sources, 2 s at Δt = 0.01 s)
for the numbers, tests/data/tiny_train.toml for the command.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from tbsym.cli import main
from tbsym.errors import InputError
from tbsym.solve.methods import montecarlo, montecarlo_tasks
from tbsym.solve.methods.montecarlo import run_mc_case, run_mc_checkpoints
from tbsym.solve.methods.montecarlo_checkpoints import Checkpoints, checkpoint_folder
from tbsym.solve.methods.montecarlo_chunks import chunk_inputs, plan_case, run_chunk, run_chunk_sums
from tbsym.solve.methods.montecarlo_statistics import EnsembleSums, StepwiseSums, peak_between_steps
from tbsym.solve.methods.task_execution import choose_executor

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "tests" / "data" / "tiny_train.toml"
SEED = 7
# Serial against Dask in double precision: a worker's BLAS is single-threaded and may round a
# product's sums in another order (the sweeps' tolerance, tests/test_sweep.py).
DASK_RTOL = 1e-9


@pytest.fixture(scope="module")
def case_and_plan(small_case):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the small case's coarse step, on purpose
        case = small_case("monte_carlo", analysis__precision="double")
        return case, plan_case(case)


def peak_relative(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a − b| over the peak |b| of each output (rows of the last-but-one axis)."""
    peak = np.max(np.abs(b), axis=-1, keepdims=True)
    return float(np.max(np.abs(a - b) / np.where(peak > 0, peak, 1.0)))


class Interrupt(Exception):
    """The injected failure of a chunk (a kill, as far as the run can tell)."""


def counting_chunks(monkeypatch, fail_after: int | None = None, failure=Interrupt) -> list[int]:
    """Count (and, after ``fail_after`` chunks, raise ``failure`` in) the chunks a serial run integrates."""
    computed: list[int] = []
    original = montecarlo_tasks.chunk_sums

    def chunk_sums(plan, task, *args):
        if fail_after is not None and len(computed) == fail_after:
            raise failure(f"chunk {task.index}")
        computed.append(task.index)
        return original(plan, task, *args)

    monkeypatch.setattr(montecarlo, "chunk_sums", chunk_sums)
    return computed


# ---------------------------------------------------------------- the sums of segments


def test_merged_segment_sums_are_the_one_pass_sums_and_keep_every_sample_extreme():
    rng = np.random.default_rng(3)
    samples = rng.standard_normal((9, 2, 3, 5))  # sample, source, output, time
    mean = rng.standard_normal((3, 5))
    whole = EnsembleSums(("a", "b"), 3, 5, capacity=9)
    for y in samples:
        whole.add_sample(list(y), mean)
    merged = EnsembleSums(("a", "b"), 3, 5, capacity=9)
    for first, last in ((0, 4), (4, 5), (5, 9)):
        part = EnsembleSums(("a", "b"), 3, 5, capacity=last - first)
        for y in samples[first:last]:
            part.add_sample(list(y), mean)
        merged.merge(EnsembleSums.from_arrays(("a", "b"), part.arrays()))  # through the checkpoint form
    assert merged.count == 9
    for name in ("a", "b", "combined"):
        np.testing.assert_allclose(merged.square[name], whole.square[name], rtol=1e-14)
        np.testing.assert_allclose(merged.linear[name], whole.linear[name], rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(merged.square["combined"], np.sum(samples.sum(axis=1) ** 2, axis=0), rtol=1e-14)
    np.testing.assert_array_equal(merged.maximum, whole.maximum)  # each sample's own: exact
    np.testing.assert_array_equal(merged.minimum, whole.minimum)
    combined = (mean + samples.sum(axis=1)).reshape(-1, 5)  # the peaks of the summed records
    np.testing.assert_array_equal(whole.maximum[2], peak_between_steps(combined).reshape(9, 3).T)
    assert np.all(whole.maximum[2] >= np.max(mean + samples.sum(axis=1), axis=-1).T)


def test_sums_accumulated_step_by_step_are_those_of_sample_after_sample():
    # the march reduces a chunk as it goes (StepwiseSums): the extremes are those of the records
    # bit for bit, the sums the same to rounding; harmonics sampled coarsely make many vertices count
    rng = np.random.default_rng(4)
    nt = 40
    t = np.arange(nt)
    samples = (np.cos(rng.uniform(0.5, 1.4, (7, 2, 3, 1)) * t + rng.uniform(0, 6.3, (7, 2, 3, 1)))
               + 0.3 * rng.standard_normal((7, 2, 3, nt)))  # sample, source, output, time
    mean = rng.standard_normal((3, nt))
    whole = EnsembleSums(("a", "b"), 3, nt, capacity=7)
    for y in samples:
        whole.add_sample(list(y), mean)
    stepwise = StepwiseSums(("a", "b"), 3, nt, 7)
    for step in range(nt):
        stepwise.add_step(step, [samples[:, source, :, step].T for source in range(2)], mean[:, step])
    sums = stepwise.finish()
    assert sums.count == 7
    np.testing.assert_array_equal(sums.maximum, whole.maximum)
    np.testing.assert_array_equal(sums.minimum, whole.minimum)
    assert np.any(sums.maximum[0] > np.max(mean + samples[:, 0], axis=-1).T)  # vertices between the steps
    for name in ("a", "b", "combined"):
        np.testing.assert_allclose(sums.square[name], whole.square[name], rtol=1e-14)
        np.testing.assert_allclose(sums.linear[name], whole.linear[name], rtol=1e-13, atol=1e-14)
    with pytest.raises(ValueError, match="expected 0"):
        StepwiseSums(("a",), 3, nt, 7).add_step(1, [samples[:, 0, :, 1].T], mean[:, 1])
    with pytest.raises(ValueError, match="1 steps added of 40"):
        early = StepwiseSums(("a",), 3, nt, 7)
        early.add_step(0, [samples[:, 0, :, 0].T], mean[:, 0])
        early.finish()


def test_each_worker_thread_builds_its_own_plan(case_and_plan):
    # a worker process may run tasks in several threads (a threaded Dask worker): a plan's system
    # and its coupled-matrix buffers serve one engine run at a time, so no two threads share one
    import threading

    case, _ = case_and_plan
    task = montecarlo_tasks.ChunkTask(0, 0, 2, 64, 1, (), case, None, "token-of-this-test")
    plans = {}

    def look_up(name):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            plans[name] = (montecarlo_tasks.worker_plan(task), montecarlo_tasks.worker_plan(task))

    for name in ("a", "b"):  # one after the other: the second finds the first's plan if they share
        thread = threading.Thread(target=look_up, args=(name,))
        thread.start()
        thread.join()
    assert plans["a"][0] is plans["a"][1] and plans["b"][0] is plans["b"][1]  # built once per thread
    assert plans["a"][0] is not plans["b"][0]
    assert plans["a"][0].model.system is not plans["b"][0].model.system


def test_a_chunk_reduced_as_it_marches_is_its_histories_reduced(case_and_plan):
    _, plan = case_and_plan
    inputs = chunk_inputs(plan, seed=3, first=0, count=6, width=64)
    histories, mean = run_chunk(plan, inputs)
    segments, marched_mean = run_chunk_sums(plan, inputs, [(0, 2), (2, 6)])
    np.testing.assert_array_equal(marched_mean, mean)
    for (start, stop), sums in zip([(0, 2), (2, 6)], segments):
        reference = EnsembleSums(plan.sources, *mean.shape, capacity=stop - start)
        for j in range(start, stop):
            reference.add_sample([histories[source][j] for source in plan.sources], mean)
        np.testing.assert_array_equal(sums.maximum, reference.maximum)
        np.testing.assert_array_equal(sums.minimum, reference.minimum)
        for name in reference.names:
            scale = np.abs(reference.square[name]).max()
            np.testing.assert_allclose(sums.square[name], reference.square[name], rtol=1e-13, atol=1e-15 * scale)


def test_checkpoint_counts_are_segments_of_one_engine_run(case_and_plan, monkeypatch):
    case, plan = case_and_plan
    computed = counting_chunks(monkeypatch)
    runs = run_mc_checkpoints(case, [3, 8], seed=SEED, plan=plan)
    alone = run_mc_case(case, 3, seed=SEED, plan=plan)
    assert computed == [0, 0]  # one chunk for the 8-sample run (cut into 3 + 5), one for the 3 alone
    # the same engine width (64) and column places: the first 3 samples' sums are the same bits
    np.testing.assert_array_equal(runs[3].variance, alone.variance)
    np.testing.assert_array_equal(runs[3].sample_max, runs[8].sample_max[..., :3])


# ---------------------------------------------------------------- serial against Dask


def test_chunks_on_a_two_worker_cluster_give_the_serial_numbers(case_and_plan):
    pytest.importorskip("distributed")
    case, plan = case_and_plan
    started = time.perf_counter()
    serial = run_mc_case(case, 20, seed=SEED, plan=plan)  # one chunk of 20, 64 wide
    serial_s = time.perf_counter() - started
    executor = choose_executor(None, 2, False, 2)
    assert executor.slots == 2 and not executor.serial
    started = time.perf_counter()
    chunks: list[tuple[int, bool]] = []
    dask = run_mc_checkpoints(case, [20], seed=SEED, plan=plan, executor=executor,
                              on_chunk=lambda index, computed: chunks.append((index, computed)))[20]
    dask_s = time.perf_counter() - started
    print(f"20 samples: serial {serial_s:.2f} s, 2 workers {dask_s:.2f} s (cluster start included)")
    assert dask.attrs["n_chunks"] == 2 and serial.attrs["n_chunks"] == 1  # at least a chunk per worker
    assert sorted(index for index, computed in chunks if computed) == [0, 1]
    for name in ("variance", "combined_variance", "sd_lower", "sd_upper", "mean"):
        assert peak_relative(getattr(dask, name), getattr(serial, name)) < DASK_RTOL, name
    assert peak_relative(dask.sample_max, serial.sample_max) < DASK_RTOL
    assert dask.n_samples == 20 and dask.seed == SEED


@pytest.mark.slow  # 11–15 s on the shared 2-core machine: a second cluster start (the default run has one)
def test_a_serial_run_stopped_after_two_chunks_resumes_on_a_two_worker_cluster(case_and_plan, monkeypatch, tmp_path):
    pytest.importorskip("distributed")
    case, plan = case_and_plan
    serial = run_mc_case(case, 20, seed=SEED, plan=plan)
    executor = choose_executor(None, 2, False, 2)
    chunks: list[tuple[int, bool]] = []
    # a serial run of 5 chunks stopped after 2, resumed on the cluster: only 3 chunks computed
    folder = tmp_path / "out.partial"
    computed = counting_chunks(monkeypatch, fail_after=2)
    with pytest.raises(Interrupt):
        run_mc_case(case, 20, seed=SEED, chunk_size=4, plan=plan, checkpoints=Checkpoints(folder))
    assert computed == [0, 1] and sorted(p.name for p in folder.glob("chunk-*")) == ["chunk-00000.npz",
                                                                                     "chunk-00001.npz"]
    chunks.clear()
    # no chunk size given: on its own the cluster would cut 2 chunks of 10; the recorded plan is kept
    resumed = run_mc_checkpoints(case, [20], seed=SEED, plan=plan, executor=executor,
                                 checkpoints=Checkpoints(folder),
                                 on_chunk=lambda index, computed: chunks.append((index, computed)))[20]
    assert sorted(chunks) == [(0, False), (1, False), (2, True), (3, True), (4, True)]
    assert resumed.attrs["n_chunks"] == 5 and resumed.attrs["chunk_size"] == 4
    for name in ("variance", "combined_variance", "sd_upper"):
        assert peak_relative(getattr(resumed, name), getattr(serial, name)) < DASK_RTOL, name


# ---------------------------------------------------------------- resuming


def test_a_run_stopped_after_two_chunks_resumes_with_the_numbers_of_an_uninterrupted_run(case_and_plan,
                                                                                         monkeypatch, tmp_path):
    case, plan = case_and_plan
    folder = tmp_path / "out.partial"
    computed = counting_chunks(monkeypatch)
    reference = run_mc_case(case, 12, seed=SEED, chunk_size=4, plan=plan)
    assert computed == [0, 1, 2]
    computed = counting_chunks(monkeypatch, fail_after=2)
    with pytest.raises(Interrupt):
        run_mc_case(case, 12, seed=SEED, chunk_size=4, plan=plan, checkpoints=Checkpoints(folder))
    assert computed == [0, 1]
    fingerprint = json.loads((folder / "fingerprint.json").read_text())
    assert fingerprint["seed"] == SEED and fingerprint["n_samples"] == [12]
    assert fingerprint["plan"]["ranges"] == [[0, 4], [4, 4], [8, 4]]
    assert fingerprint["precision"] == "double" and fingerprint["tbsym_version"]

    # another seed, sample count or chunk size is refused, the checkpoints kept
    for changes, said in (({"seed": SEED + 1}, f"seed {SEED} (here {SEED + 1})"),
                          ({"n_samples": 24}, "n samples 12 (here 24)"),
                          ({"chunk_size": 5}, "chunk size 4 (here 5)")):
        arguments = {"n_samples": 12, "seed": SEED, "chunk_size": 4} | changes
        with pytest.raises(InputError, match=r"^" + str(folder) + r": checkpoints of another run \(.*"
                           + said.replace("(", r"\(").replace(")", r"\)")) as refusal:
            run_mc_case(case, plan=plan, checkpoints=Checkpoints(folder), **arguments)
        assert "\n" not in str(refusal.value) and f"remove {folder}" in str(refusal.value)
    louder = dataclasses.replace(case, text=case.text + "# louder\n")
    with pytest.raises(InputError, match=r"the case file's text differs"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the small case's coarse step
        run_mc_case(louder, 12, seed=SEED, chunk_size=4, checkpoints=Checkpoints(folder))
    assert sorted(p.name for p in folder.iterdir()) == ["chunk-00000.npz", "chunk-00001.npz", "fingerprint.json"]

    # a chunk file a power loss truncated is integrated again; the others are read back
    (folder / "chunk-00001.npz").write_bytes(b"PK\x03\x04 truncated")
    computed = counting_chunks(monkeypatch)
    said: list[str] = []
    resumed = run_mc_case(case, 12, seed=SEED, plan=plan, checkpoints=Checkpoints(folder), notify=said.append)
    assert computed == [1, 2]  # chunk 0 from its checkpoint; no --chunk-size: the recorded plan
    assert said == [f"resuming from {folder}: 1 of 3 chunk(s) finished",
                    f"{folder}: chunk(s) 1 unreadable, integrated again"]
    # in-process, the same chunk plan: the same sums added in the same order, bit for bit
    for name in ("variance", "combined_variance", "sd_lower", "sd_upper", "mean", "sample_max", "sample_min"):
        np.testing.assert_array_equal(getattr(resumed, name), getattr(reference, name), err_msg=name)
    assert resumed.attrs == reference.attrs


def test_a_folder_that_is_not_a_checkpoint_folder_is_refused(case_and_plan, tmp_path):
    case, plan = case_and_plan
    folder = tmp_path / "out.partial"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"out.partial: not a tbsym mc checkpoint folder \(it holds notes.txt\)"):
        run_mc_case(case, 4, seed=SEED, plan=plan, checkpoints=Checkpoints(folder))
    assert checkpoint_folder(tmp_path / "a" / "b") == (tmp_path / "a" / "b.partial").resolve()


# ---------------------------------------------------------------- the command


def test_tbsym_mc_killed_after_two_chunks_resumes_with_the_same_command(tmp_path, monkeypatch, capsys):
    out = tmp_path / "mc"
    command = ["mc", str(TINY), "--samples", "8", "--seed", "3", "-o", str(out), "--chunk-size", "2", "-q"]
    computed = counting_chunks(monkeypatch, fail_after=2, failure=lambda text: KeyboardInterrupt())
    assert main(command) == 130
    assert capsys.readouterr().err.strip() == "tbsym mc: interrupted"
    assert not out.exists() and sorted(p.name for p in (tmp_path / "mc.partial").iterdir()) == [
        "chunk-00000.npz", "chunk-00001.npz", "fingerprint.json"]
    assert main(command[:5] + ["4"] + command[6:]) == 2  # another seed: refused, one line
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "seed 3 (here 4)" in err and f"{out}.partial" in err
    assert not out.exists()

    computed = counting_chunks(monkeypatch)
    assert main(command) == 0
    assert computed == [2, 3]  # the two finished chunks are not integrated again
    assert (out / "results.nc").is_file() and not (tmp_path / "mc.partial").exists()
    again = tmp_path / "again"
    assert main(command[:7] + [str(again)] + command[8:]) == 0
    assert computed == [2, 3, 0, 1, 2, 3]
    from tbsym.solve.io.results import read_results

    first, second = read_results(out), read_results(again)
    np.testing.assert_array_equal(first["variance"].values, second["variance"].values)
    np.testing.assert_array_equal(first["sd"].values, second["sd"].values)


@pytest.mark.parametrize("options, said", [
    (["--workers", "0"], "--workers = 0: expected an integer >= 1"),
    (["--workers", "2", "--serial"], "--workers 2 and --serial exclude each other"),
    (["--serial", "--scheduler", "tcp://127.0.0.1:9"], "--serial and --scheduler exclude each other"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], "--workers sets the size of a LocalCluster"),
    (["--scheduler", "not an address::"], "--scheduler not an address::: not a scheduler address"),
])
def test_bad_execution_options_are_one_line_and_leave_nothing(tmp_path, capsys, options, said):
    out = tmp_path / "mc"
    assert main(["mc", str(TINY), "--samples", "4", "--seed", "1", "-o", str(out), *options]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and said in err, err
    assert list(tmp_path.iterdir()) == []


def test_an_unreachable_scheduler_is_one_line_within_seconds_and_leaves_nothing(tmp_path):
    pytest.importorskip("distributed")
    started = time.perf_counter()
    completed = subprocess.run(
        [sys.executable, "-m", "tbsym", "mc", str(TINY), "--samples", "4", "--seed", "1", "-o",
         str(tmp_path / "mc"), "--scheduler", "tcp://127.0.0.1:9"],
        capture_output=True, text=True, timeout=60, cwd=REPO,
    )
    assert completed.returncode == 2, completed.stderr
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and "--scheduler tcp://127.0.0.1:9: cannot connect" in lines[0], completed.stderr
    assert time.perf_counter() - started < 30
    assert list(tmp_path.iterdir()) == []


def test_tbsym_mc_killed_with_sigkill_resumes_from_the_chunks_on_disk(tmp_path, small_case, monkeypatch):
    """A real kill -9 between two chunks: the chunk files written so far are whole (temporary
    name, flushed, renamed), and the same command integrates only the others."""
    import os
    import signal

    from tbsym.solve.io.toml_writer import toml_text

    path = tmp_path / "small.toml"
    path.write_text(toml_text(small_case.table("monte_carlo")), encoding="utf-8")
    out, partial = tmp_path / "mc", tmp_path / "mc.partial"
    command = ["mc", str(path), "--samples", "24", "--seed", "5", "--chunk-size", "3", "-o", str(out), "-q"]
    process = subprocess.Popen([sys.executable, "-m", "tbsym", *command], cwd=REPO, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    try:
        deadline = time.monotonic() + 120
        while process.poll() is None and len(list(partial.glob("chunk-*.npz"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    kept = sorted(int(p.stem.split("-")[1]) for p in partial.glob("chunk-*.npz"))
    assert 2 <= len(kept) < 8 and not out.exists()
    computed = counting_chunks(monkeypatch)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the small case's coarse step
        assert main(command) == 0
    assert sorted(computed) == sorted(set(range(8)) - set(kept))
    assert (out / "results.nc").is_file() and not partial.exists()


def test_tbsym_mc_on_a_running_scheduler_writes_the_result_of_a_serial_run(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    command = ["mc", str(TINY), "--samples", "6", "--seed", "2", "--chunk-size", "2", "-q"]
    assert main([*command, "-o", str(tmp_path / "serial")]) == 0
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        assert main([*command, "-o", str(tmp_path / "dask"), "--scheduler", cluster.scheduler_address]) == 0
    assert not (tmp_path / "dask.partial").exists()
    from tbsym.solve.io.results import read_results

    serial, dask = read_results(tmp_path / "serial"), read_results(tmp_path / "dask")
    assert dask.attrs["n_chunks"] == serial.attrs["n_chunks"] == 3
    assert peak_relative(dask["variance"].values, serial["variance"].values) < DASK_RTOL


def test_the_python_api_runs_the_chunks_on_a_scheduler_with_the_serial_numbers(case_and_plan, tmp_path):
    distributed = pytest.importorskip("distributed")
    import tbsym

    case, plan = case_and_plan
    serial = run_mc_case(case, 20, seed=SEED, plan=plan)
    out = tmp_path / "api"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        dask = tbsym.run_monte_carlo(case, 20, SEED, out, scheduler=cluster.scheduler_address)
    for name in ("variance", "combined_variance", "sd_lower", "sd_upper", "mean"):
        assert peak_relative(getattr(dask, name), getattr(serial, name)) < DASK_RTOL, name
    assert (out / "results.nc").is_file() and not (tmp_path / "api.partial").exists()  # chunks kept until written


@pytest.mark.parametrize("options, said", [({"workers": 0}, "workers = 0"),
                                           ({"workers": 2, "scheduler": "tcp://127.0.0.1:9"}, "with scheduler")])
def test_bad_execution_options_of_the_python_api_are_one_line_naming_them(case_and_plan, tmp_path, options, said):
    import tbsym

    with pytest.raises(InputError, match=said) as raised:
        tbsym.run_monte_carlo(case_and_plan[0], 20, SEED, tmp_path / "out", **options)
    assert "\n" not in str(raised.value) and not (tmp_path / "out").exists()
