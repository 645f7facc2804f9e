"""Monte Carlo checkpoints: every finished chunk's ensemble sums on disk, so that a killed run resumes.

The folder (``tbsym mc … -o DIR`` uses ``DIR.partial`` beside DIR, which stays "new or empty,
written in one step") holds

* ``fingerprint.json``: what the sums depend on — the case (its text and resolved table, the
  model's outputs, the sources' parameters), the seed, the sample counts, the precision, the
  tbsym version — and the chunk plan the sums were cut by (chunk ranges, run width and the
  chunk size asked for);
* ``chunk-NNNNN.npz`` per finished chunk: its segments' sums
  (:meth:`~tbsym.solve.methods.montecarlo_statistics.EnsembleSums.arrays`), its gravity mean and
  the fingerprint's digest, written to a temporary name, flushed to the disk and renamed, so that a
  kill or a power loss leaves the whole file or none.

A re-run of the same command reads the finished chunks and integrates only the others; the
numbers are those of the uninterrupted run (the same chunk plan, the same sums, added in the
same order). A folder whose fingerprint differs is **refused** (InputError: one line naming what
differs): its chunks may hold hours of work that a changed seed or case would otherwise discard
without a word; the user removes the folder, or reruns the command that made it. The chunk plan
is recorded rather than compared: a resumed run keeps the plan of the first (a different
``--workers`` only changes where the rest runs); a different explicit chunk size is refused.
A chunk file that cannot be read (a disk that lost it) is integrated again. The folder is
removed by the caller once the result is published.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from contextlib import suppress
from pathlib import Path

import numpy as np

from tbsym import __version__
from tbsym.errors import InputError
from tbsym.solve.methods.montecarlo_statistics import EnsembleSums

FINGERPRINT_FILE = "fingerprint.json"
FORMAT = 1
# What the fingerprint compares, with how a difference is said (value shown, or only "differs").
_SHOWN = ("n_samples", "seed", "precision", "tbsym_version", "format")
_SAID = {"case_text": "the case file's text", "case": "the case", "outputs": "the outputs",
         "sources": "the sources' parameters"}


def checkpoint_folder(directory) -> Path:
    """The checkpoint folder of the result directory ``directory``: ``NAME.partial`` beside it
    (symbolic links resolved, as for the directory itself)."""
    target = Path(directory).expanduser().resolve()
    return target.with_name(target.name + ".partial")


def checkpoints_beside(target, out) -> "Checkpoints":
    """The :class:`Checkpoints` of the result directory ``target`` (checked, resolved), shown to
    the user as ``OUT.partial`` with ``out`` as they gave it."""
    return Checkpoints(checkpoint_folder(target), shown=f"{str(out).rstrip('/')}.partial")


def run_identity(plan, counts, seed: int) -> dict:
    """The fingerprint's identity part of a run of ``plan`` (a McPlan) reporting ``counts``."""
    case = plan.case
    sources = [{"name": source.name, **source.attrs(), **sampler.attrs()}
               for source, sampler in zip(plan.model.sources, plan.samplers)]
    return {
        "format": FORMAT,
        "tbsym_version": __version__,
        "case_text": case.text,
        "case": _plain(case.resolved),
        "outputs": [output.name for output in plan.model.outputs],
        "sources": _plain(sources),
        "n_samples": [int(n) for n in counts],
        "seed": int(seed),
        "precision": case.precision,
    }


def _plain(value):
    """``value`` as JSON would read it back (tuples as lists, numbers as floats or ints)."""
    return json.loads(json.dumps(value, sort_keys=True, default=_json_default))


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return repr(value)


def digest(fingerprint: dict) -> str:
    return hashlib.sha256(json.dumps(fingerprint, sort_keys=True).encode()).hexdigest()[:16]


class Checkpoints:
    """The checkpoint folder ``path`` of one run: :meth:`open` it before the run starts."""

    def __init__(self, path, shown: str | None = None):
        self.path = Path(path)
        self.shown = shown or str(path)  # the folder as the user should read it
        self.fingerprint: dict | None = None
        self.unreadable: list[int] = []

    def open(self, identity: dict, plan: dict) -> tuple[dict, dict[int, tuple[list[EnsembleSums], np.ndarray]]]:
        """``(plan, finished)``: the chunk plan to use (``plan`` {"ranges", "width", "chunk_size"}
        for a new run, the recorded one for a resumed run) and the finished chunks' (segments,
        mean) by chunk index. Creates nothing; InputError (one line) for a folder of another run
        or one that is not a checkpoint folder."""
        plan = _plain(plan)
        target = self.path
        if not target.exists():
            self.fingerprint = {**identity, "plan": plan}
            return plan, {}
        if not target.is_dir():
            raise InputError(f"{self.shown}: exists and is not a directory; tbsym mc keeps its checkpoints there: "
                             "remove it or choose another output directory")
        names = sorted(os.listdir(target))
        if FINGERPRINT_FILE not in names:
            if names:
                raise InputError(f"{self.shown}: not a tbsym mc checkpoint folder (it holds {', '.join(names[:3])}); "
                                 "remove it or choose another output directory")
            self.fingerprint = {**identity, "plan": plan}
            return plan, {}
        try:
            recorded = json.loads((target / FINGERPRINT_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError) as error:
            raise InputError(f"{self.shown}/{FINGERPRINT_FILE}: unreadable ({error}); remove {self.shown} "
                             "to start afresh") from None
        differences = _differences(recorded, identity)
        asked = plan.get("chunk_size")
        if not differences and asked is not None and asked != recorded.get("plan", {}).get("chunk_size"):
            differences = [f"chunk size {recorded.get('plan', {}).get('chunk_size')} (here {asked})"]
        if differences:
            raise InputError(f"{self.shown}: checkpoints of another run ({'; '.join(differences)}): rerun that "
                             f"command to finish it, or remove {self.shown} to start afresh")
        self.fingerprint = recorded
        plan = recorded["plan"]
        return plan, self._finished(plan, tuple(source["name"] for source in identity["sources"]))

    def _finished(self, plan: dict, sources: tuple[str, ...]):
        wanted = digest(self.fingerprint)
        finished = {}
        for index in range(len(plan["ranges"])):
            path = self.path / _chunk_name(index)
            if not path.exists():
                continue
            try:
                with np.load(path, allow_pickle=False) as data:
                    if str(data["digest"]) != wanted:
                        raise ValueError("another run's chunk")
                    segments = [EnsembleSums.from_arrays(sources, {key.split("_", 1)[1]: data[key]
                                                                          for key in data.files
                                                                          if key.startswith(f"s{k}_")})
                                for k in range(int(data["n_segments"]))]
                    mean = np.array(data["mean"])
                finished[index] = (segments, mean)
            except Exception:  # truncated, foreign or unreadable: integrate it again
                self.unreadable.append(index)
        return finished

    def save(self, index: int, segments: list[EnsembleSums], mean: np.ndarray) -> None:
        """Write chunk ``index``'s sums atomically (the folder and its fingerprint first, once)."""
        if self.fingerprint is None:
            raise RuntimeError("Checkpoints.save before open")
        if not (self.path / FINGERPRINT_FILE).exists():
            self.path.mkdir(parents=True, exist_ok=True)
            _write_atomic(self.path / FINGERPRINT_FILE,
                          lambda handle: handle.write(json.dumps(self.fingerprint, indent=1, sort_keys=True).encode()))
        arrays = {"digest": np.array(digest(self.fingerprint)), "n_segments": np.array(len(segments)),
                  "mean": mean}
        for k, sums in enumerate(segments):
            arrays.update({f"s{k}_{key}": value for key, value in sums.arrays().items()})
        _write_atomic(self.path / _chunk_name(index), lambda handle: np.savez(handle, **arrays))

    def remove(self) -> None:
        """Remove the folder (the run's result is published)."""
        shutil.rmtree(self.path, ignore_errors=True)


def _chunk_name(index: int) -> str:
    return f"chunk-{index:05d}.npz"


def _differences(recorded: dict, identity: dict) -> list[str]:
    found = []
    for key in (*_SHOWN, *_SAID):
        if recorded.get(key) != identity.get(key):
            if key in _SHOWN:
                name = key.replace("_", " ")
                found.append(f"{name} {_short(recorded.get(key))} (here {_short(identity.get(key))})")
            else:
                found.append(f"{_SAID[key]} differs")
    return found


def _short(value) -> str:
    if isinstance(value, list) and len(value) == 1:
        value = value[0]
    return str(value)


def _write_atomic(path: Path, write) -> None:
    """Write ``path`` through a temporary file beside it, flushed to the disk, then renamed."""
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        with suppress(OSError):
            os.unlink(temporary)
        raise
    with suppress(OSError):  # the rename itself survives a power loss once the folder is flushed
        folder = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)
