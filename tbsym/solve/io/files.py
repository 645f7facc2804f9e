"""Reading user files and writing result directories, with the toolkit's error conventions.

* :func:`read_toml` turns every way a TOML file can be unreadable into one InputError line naming
  the file.
* :func:`check_output_directory` says, before any computation, whether a result can be published
  at an output directory (the cheap probe the commands run first).
* :func:`staged_directory` writes a result directory atomically: every file goes into one hidden
  staging folder beside the output directory, ``.NAME.tbsym-partial-PID-HOST-XXXX``, which becomes
  the output directory in one rename only when everything was written (over an earlier result:
  one atomic exchange, then the old folder is deleted), so an error, an interrupt or a kill leaves
  either the previous complete result or the new complete one, never a mix.

Output directory rules (``overwrite`` True or False, what the commands use): a new or empty
directory is written; one holding an earlier tbsym result (a ``results.nc`` or ``history.nc``
written by tbsym and nothing but tbsym's result files) only with ``overwrite``, and then it is
replaced as a whole; any other non-empty directory never, even with ``overwrite``. Staging
folders that a killed process left beside the output directory are removed by the next
successful write of that directory once no live process owns them (the PID and a host tag are
in their name).
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import os
import re
import shutil
import socket
import tempfile
import time
import tomllib
from contextlib import contextmanager, suppress
from pathlib import Path

from tbsym.errors import InputError
from tbsym.solve.io.figure_style import RESULT_FIGURE_NAMES

# Every file name tbsym writes into a result directory (run, mc, history); a directory holding
# anything else is the user's and is never replaced. Listed here, not taken from the writers,
# because they import this module (the figures' names come from the style module, which imports
# nothing of tbsym's but the errors).
RESULT_FILE_NAMES = RESULT_FIGURE_NAMES | frozenset({
    "results.nc", "summary.json", "assessment.json",
    "history.nc", "history.csv", "history.png",
    "ground_motion.json", "ground_motion.png", "record_set.json",
})
# A directory is a tbsym result when one of these files carries the attribute tbsym writes.
RESULT_MARKERS = {"results.nc": "tbsym_result_format", "history.nc": "tbsym_version",
                  "ground_motion.json": "tbsym_result_format", "record_set.json": "tbsym_result_format"}
# Testing hook: when set to a path, the writer creates that file just before the publishing
# rename and waits while it exists, so that a test can kill the process in the gap.
HOLD_BEFORE_PUBLISH = "TBSYM_TEST_HOLD_BEFORE_PUBLISH"
# earlier tbsym versions staged inside an existing output directory under this prefix
_INNER_STAGING_PREFIX = ".tbsym-partial-"
_HOST_TAG = hashlib.sha1(socket.gethostname().encode("utf-8", "replace")).hexdigest()[:8]


def read_toml(path, what: str = "file", missing_hint: str = "") -> tuple[str, dict]:
    """The text and parsed table of a TOML file; InputError naming ``path`` (a ``what`` file)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such {what} file{missing_hint}") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read the {what} file: {error}") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"{path}: not valid TOML: {error}") from None


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# --------------------------------------------------------------------------------------------
# What is at the output path
# --------------------------------------------------------------------------------------------


def _target(directory, field: str) -> Path:
    """The output path with symlinks resolved (a symlinked output directory is replaced where it
    points, the link kept); InputError for an empty path, which would mean the current directory."""
    if str(directory).strip() == "":
        raise InputError(f"{field} {str(directory)!r}: an empty path; expected the path of an output directory")
    return Path(directory).expanduser().resolve()


def _has_marker(path: Path, attribute: str) -> bool:
    if path.suffix == ".json":  # ground_motion.json: a top-level key
        try:
            import json

            return attribute in json.loads(path.read_text(encoding="utf-8"))
        except Exception:  # unreadable or not JSON: not tbsym's
            return False
    try:
        from tbsym.solve.io.netcdf_files import global_attribute

        return global_attribute(path, attribute) is not None  # netCDF3 or netCDF4, the header only
    except Exception:  # unreadable or not netCDF: not tbsym's
        return False


def result_folder_state(directory) -> tuple[str, list[str]]:
    """``("empty" | "result" | "foreign", names)`` of an existing directory: "result" when it
    holds a tbsym result and nothing but tbsym's result files; for "foreign" the names that make
    it so (all names when none carries the marker)."""
    directory = Path(directory)
    names = sorted(os.listdir(directory))
    if not names:
        return "empty", []
    foreign = [name for name in names if name not in RESULT_FILE_NAMES and not name.startswith(_INNER_STAGING_PREFIX)]
    if foreign:
        return "foreign", foreign
    if any(name in names and _has_marker(directory / name, attribute) for name, attribute in RESULT_MARKERS.items()):
        return "result", []
    return "foreign", names


def _refusal(shown, state: str, names: list[str], field: str) -> InputError:
    option = "--overwrite" if field.startswith("--") else "overwrite=True"
    if state == "result":
        return InputError(f"{shown}: holds an earlier tbsym result; give {option} to replace it as a whole, "
                          "or choose another output directory")
    listed = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
    return InputError(f"{shown}: not empty and not a tbsym result (it holds {listed}); tbsym writes only into a "
                      f"new or empty directory or, with {option}, over an earlier tbsym result: choose another "
                      "output directory")


def _probe(parent: Path, name: str) -> None:
    """Create and remove a staging-like folder in ``parent``: the rename needs exactly that."""
    probe = tempfile.mkdtemp(prefix=_staging_prefix(name, "probe"), dir=parent)
    os.rmdir(probe)


def check_output_directory(directory, overwrite: bool = False, *, what: str = "results",
                           field: str = "output directory") -> Path:
    """Check, before computing, that a result can be published at ``directory`` under the rules
    of the module docstring (without creating anything): the path is not empty, is not a file,
    a missing directory's nearest existing ancestor is a writable directory, an existing one is
    empty or (with ``overwrite``) an earlier tbsym result, and it is not the current directory
    (which a whole-directory replacement would pull from under the shell). ``field`` names the
    option in messages (e.g. "--out"). Returns the resolved path; InputError naming it otherwise."""
    target = _target(directory, field)
    if target.exists() or target.is_symlink():
        if not target.is_dir():
            raise InputError(f"{directory}: exists and is not a directory; expected an output directory")
        cwd = Path.cwd().resolve()
        if target == cwd or target in cwd.parents:
            raise InputError(f"{directory}: is the current directory (or holds it); give a new directory's path")
        try:
            state, names = result_folder_state(target)
        except OSError as error:
            raise InputError(f"{directory}: cannot read the output directory ({error.strerror or error})") from None
        if state == "foreign" or (state == "result" and not overwrite):
            raise _refusal(directory, state, names, field)
        ancestor = target.parent
    else:
        ancestor = target.parent
        while not (ancestor.exists() or ancestor.is_symlink()):
            ancestor = ancestor.parent
        if not ancestor.is_dir():
            raise InputError(f"{directory}: {ancestor} is not a directory; expected an output directory path")
    try:
        _probe(ancestor, target.name)
    except OSError as error:
        raise InputError(f"{directory}: cannot write the {what} in {ancestor} ({error.strerror or error})") from None
    return target


# --------------------------------------------------------------------------------------------
# Staging and publishing
# --------------------------------------------------------------------------------------------


def _staging_prefix(name: str, kind: str = "partial") -> str:
    return f".{name}.tbsym-{kind}-{os.getpid()}-{_HOST_TAG}-"


def _owner_alive(pid: int | None, host: str | None) -> bool:
    if pid is None:
        return False  # an earlier tbsym's staging name: no owner recorded, nothing writes it now
    if host != _HOST_TAG or pid == os.getpid():
        return True  # another machine's process cannot be asked; our own may still be writing
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. another user's live process
        return True
    return True


def remove_stale_staging(directory) -> list[Path]:
    """Remove the staging, probe and set-aside folders of the output ``directory`` that no live
    process owns (left by a killed write); returns them."""
    target = Path(directory)
    pattern = re.compile(rf"\.{re.escape(target.name)}\.tbsym-(?:partial|probe|old)-(?:(\d+)-([0-9a-f]{{8}})-)?")
    removed = []
    with suppress(OSError):
        for entry in target.parent.iterdir():
            match = pattern.match(entry.name)
            if match is None or not entry.is_dir() or entry.is_symlink():
                continue
            pid = None if match.group(1) is None else int(match.group(1))
            if not _owner_alive(pid, match.group(2)):
                shutil.rmtree(entry, ignore_errors=True)
                removed.append(entry)
    return removed


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories atomically (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    try:
        rename = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if rename(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _replace_whole(staging: Path, target: Path) -> Path:
    """Put ``staging`` at ``target`` (an existing directory); returns where the old one now is."""
    if _exchange(staging, target):
        return staging
    # Without an atomic exchange a kill between the two renames leaves the old result set aside
    # under a hidden name (and nothing at ``target``) for the tiny time between them.
    aside = Path(tempfile.mkdtemp(prefix=_staging_prefix(target.name, "old"), dir=target.parent))
    os.rename(target, aside)  # onto the empty placeholder
    os.rename(staging, target)
    return aside


def _hold_before_publish() -> None:
    hold = os.environ.get(HOLD_BEFORE_PUBLISH)
    if hold:
        Path(hold).touch()
        while os.path.exists(hold):
            time.sleep(0.02)


def _make_parents(path: Path, created: list[Path]) -> None:
    """Create the missing ancestors of ``path``, recording each in ``created`` (deepest first)
    as soon as it exists, so that a failure half-way can still remove them."""
    missing = []
    for ancestor in path.parents:
        if ancestor.exists() or ancestor.is_symlink():
            break
        missing.append(ancestor)
    for ancestor in reversed(missing):
        ancestor.mkdir()
        created.insert(0, ancestor)


@contextmanager
def staged_directory(directory, what: str = "results", last: str | None = None, *,
                     overwrite: bool | None = None, field: str = "output directory"):
    """Yield a staging folder beside ``directory``; on success publish its content there.

    ``overwrite`` True or False: the rules of the module docstring (checked on entry and again
    when publishing); the staging folder becomes ``directory`` in one rename, or replaces an
    earlier result as a whole. ``overwrite`` None (the default, kept for callers that keep their
    own files in the directory, like a sweep's case folders): a new directory is the staging
    folder renamed; into an existing one the files are moved one by one, replacing same-named
    files, ``last`` (the file whose presence marks a complete result) at the end.

    Raises InputError naming ``directory`` when it cannot be written or is refused; nothing of
    the staging folder, nor of the parents it created, remains after an exception. ``field``
    names the option in messages.
    """
    shown = directory
    if overwrite is None:
        target = _target(directory, field)
        if target.exists() and not target.is_dir():
            raise InputError(f"{shown}: exists and is not a directory; expected an output directory")
    else:
        target = check_output_directory(directory, overwrite, what=what, field=field)
    staging = None
    created: list[Path] = []
    try:
        _make_parents(target, created)
        staging = Path(tempfile.mkdtemp(prefix=_staging_prefix(target.name), dir=target.parent))
        os.chmod(staging, 0o777 & ~_umask())  # mkdtemp is private; DIR gets the ordinary mode
        yield staging
        _hold_before_publish()
        if not target.exists():
            staging.rename(target)
            staging = None
        elif overwrite is None:
            names = sorted(p.name for p in staging.iterdir())
            if last in names:
                names.remove(last)
                names.append(last)
            for name in names:
                os.replace(staging / name, target / name)
        else:
            state, names = result_folder_state(target)
            if state == "empty":
                staging.rename(target)  # rename(2) replaces an empty directory
                staging = None
            elif state == "result" and overwrite:
                staging = _replace_whole(staging, target)  # now the old result, deleted below
            else:
                raise _refusal(shown, state, names, field)
        created.clear()
        remove_stale_staging(target)
    except OSError as error:
        raise InputError(f"{shown}: cannot write the {what} ({error.strerror or error})") from None
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
        for parent in created:
            with suppress(OSError):
                parent.rmdir()


@contextmanager
def staged_file(path):
    """Yield a temporary path beside ``path``; it replaces ``path`` when the block succeeds and is
    removed when it fails, so a crash leaves the previous file or none (mode as for a new file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(handle)
    try:
        yield Path(temporary)
        os.chmod(temporary, 0o666 & ~_umask())
        os.replace(temporary, path)
    except BaseException:
        with suppress(OSError):
            os.unlink(temporary)
        raise
