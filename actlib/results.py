"""Cached results of full-mode runs: JSON files with provenance, checked against a manifest.

``data/results/<name>.json`` holds one experiment cell's numbers together with where they came
from (git commit, config, seeds, wall time, machine, library versions). ``data/manifest.json``
lists the sha256 and size of every committed file under ``data/``. A result whose file does not
match its manifest entry (truncated, edited by hand, half-written) is refused with
:class:`ResultIntegrityError`, and a missing one raises ``FileNotFoundError`` naming the command
that regenerates it. ``data/checkpoints/<name>.npz`` holds a few small trained parameter sets
(e.g. the encoders behind Chapter 3's traversals), checked against the same manifest and loaded
without pickles into the structure of a freshly initialised model.

A write never loses a record
----------------------------
The manifest is ``{"format": 1, "files": {path: {"sha256", "size"}}}`` and, only while a write is
in flight or after one was killed, ``"pending": {path: {"sha256", "size"}}``. A reader accepts a
file that matches its ``files`` entry *or* its ``pending`` entry. A writer (:func:`save_result`,
:func:`save_checkpoint`) holds the manifest lock (``flock`` on ``data/.manifest.lock``) for the
whole write and takes four steps, each of them a single atomic rename (or nothing):

1. write the new bytes to a temporary ``.<file name>.*.tmp`` beside the target and fsync it;
2. record their sha256 and size as the target's ``pending`` entry (the manifest is replaced whole);
3. rename the temporary file onto the target;
4. make the pending entry the target's ``files`` entry and drop it from ``pending``.

Up to step 3 the target holds the old bytes, which match ``files``; from step 3 on it holds the new
bytes, which match ``pending`` until step 4 makes them the ``files`` entry. So a SIGKILL at any
point leaves the old record or the new one readable, never neither (each rename is followed by an
fsync of its folder, so the renames also reach the disk in this order). A killed write can leave
an unreferenced temporary file and a pending entry; :func:`clean_stale_temporaries` removes the one
and settles the other under the lock, and ``python -m actlib.reproduce`` calls it before a run
(through :func:`check_store`). A failed write (a folder that cannot be written) fails at step 1
or 2 and changes nothing. Readers take the lock shared, so they never pair a manifest and a file
from two moments of one write.

The search journals of :mod:`actlib.experiments.tuning` (``data/tuning/*.jsonl``) are append-only
and grow with every trial: they are not listed in the manifest, and :func:`verify_manifest` checks
that each of their lines is a JSON object instead.

What is refused
---------------
Every malformed thing is a :class:`ResultIntegrityError` naming its file: a file matching neither
entry or having none; a record of the wrong shape (not a JSON object, a field missing or
mistyped, another name than its file's); a symbolic link anywhere below ``data/``
(``results/x.json -> y.json`` must not pass y's numbers off as x's). A manifest that is not UTF-8
JSON of the shape above, or that is missing from a folder holding stored files (each of them
would be refused, and rerun by ``reproduce``), is a :class:`ManifestError` whose message gives the
remedy, ``git checkout data/manifest.json``; nothing ever replaces it by an empty one. A folder
holding neither a manifest nor any stored file is a new, empty store (a fresh ``$ACTLIB_DATA``):
its first write creates the manifest.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import fcntl
import io
import json
import math
import os
import platform
import stat
import subprocess
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path, PurePosixPath
from typing import Any, NamedTuple

import numpy as np

from actlib import checks
from actlib._io import load_npz, npz_bytes, sha256_bytes

__all__ = ["ResultIntegrityError", "ManifestError", "data_dir", "provenance", "save_result",
           "load_result", "Lookup", "lookup", "verify_manifest", "check_store", "clean_stale_temporaries", "result_path",
           "checkpoint_path", "save_checkpoint", "load_checkpoint"]

ENV_DATA = "ACTLIB_DATA"
_REPO = Path(__file__).resolve().parents[1]
_FORMAT = 1
_LOCK_NAME = ".manifest.lock"
#: What restores a damaged or deleted manifest (in the repository's own data/ folder).
MANIFEST_REMEDY = "git checkout data/manifest.json"
#: Age after which a temporary file under data/ is stale even if no lock says so: code writing
#: there outside the lock (an earlier actlib, ``_io.atomic_write_bytes``) holds one for milliseconds.
_STALE_AFTER_S = 60.0
_HEX = frozenset("0123456789abcdef")


class ResultIntegrityError(ValueError):
    """A stored file cannot be trusted: it does not match its manifest entry, has none, is
    malformed, or is a symbolic link."""


class ManifestError(ResultIntegrityError):
    """``data/manifest.json`` itself is missing beside stored files, or malformed."""


def data_dir() -> Path:
    """The ``data/`` folder of the repository (``$ACTLIB_DATA`` overrides it)."""
    return Path(os.environ.get(ENV_DATA) or _REPO / "data")


def _check_name(name: str, kind: str) -> str:
    if not isinstance(name, str) or not name or name.startswith(".") or not all(
            c.isalnum() or c in "_-." for c in name):
        raise ValueError(f"{kind} name must use letters, digits, '_', '-' or '.'; got {name!r}")
    return name


def result_path(name: str) -> Path:
    """Where the result ``name`` lives: ``data/results/<name>.json``."""
    return data_dir() / "results" / f"{_check_name(name, 'result')}.json"


def checkpoint_path(name: str) -> Path:
    """Where the checkpoint ``name`` lives: ``data/checkpoints/<name>.npz``."""
    return data_dir() / "checkpoints" / f"{_check_name(name, 'checkpoint')}.npz"


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(_REPO), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10, check=True)
        dirty = subprocess.run(["git", "-C", str(_REPO), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() + ("-dirty" if dirty else "")


def provenance() -> dict[str, Any]:
    """Where a result comes from: commit, time, machine, library versions."""
    import jax

    from actlib._version import __version__

    return {
        "git_commit": _git_commit(),
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "processor": platform.machine(),
                    "cpu_count": os.cpu_count(), "jax_backend": jax.default_backend()},
        "versions": {"python": platform.python_version(), "jax": jax.__version__, "actlib": __version__},
    }


# --------------------------------------------------------------------------------------------
# the manifest
# --------------------------------------------------------------------------------------------

class _Manifest(NamedTuple):
    """The two sections of the manifest: registered files, and writes in flight (or killed)."""

    files: dict[str, dict[str, Any]]
    pending: dict[str, dict[str, Any]]


def _manifest_path() -> Path:
    return data_dir() / "manifest.json"


def _relative(path: Path) -> str:
    return path.relative_to(data_dir()).as_posix()


def _manifest_error(reason: str) -> ManifestError:
    return ManifestError(
        f"{_manifest_path()} {reason}. Every stored result is checked against it, so nothing can be "
        f"read or stored until it is restored: {MANIFEST_REMEDY} (for a data folder outside the "
        f"repository, ${ENV_DATA}, restore its manifest.json from where the folder came)")


def _no_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def _parse_json(data: bytes):
    """``data`` as UTF-8 JSON without NaN/Infinity (raises UnicodeDecodeError or ValueError)."""
    return json.loads(data.decode("utf-8"), parse_constant=_no_constant)


def _json_bytes(obj) -> bytes:
    """``obj`` as indented, key-sorted UTF-8 JSON (ValueError for NaN/Inf)."""
    return (json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n").encode("utf-8")


def _entry_problem(key, entry) -> str | None:
    if not isinstance(key, str) or key in ("", ".") or PurePosixPath(key).as_posix() != key \
            or key.startswith("/") or ".." in PurePosixPath(key).parts:
        return f"{key!r} is not a path inside the data folder"
    if not isinstance(entry, dict):
        return f"the entry of {key!r} is a {type(entry).__name__}, not an object"
    digest, size = entry.get("sha256"), entry.get("size")
    if not (isinstance(digest, str) and len(digest) == 64 and set(digest) <= _HEX):
        return f"the entry of {key!r} has no valid \"sha256\" (64 lowercase hex digits): {digest!r}"
    if type(size) is not int or size < 0:
        return f"the entry of {key!r} has no valid \"size\" (a non-negative integer): {size!r}"
    return None


def _section(manifest: dict, name: str) -> dict[str, dict[str, Any]]:
    section = manifest.get(name, {})
    if not isinstance(section, dict):
        raise _manifest_error(f"has a \"{name}\" that is a {type(section).__name__}, not an object")
    for key, entry in section.items():
        problem = _entry_problem(key, entry)
        if problem is not None:
            raise _manifest_error(f"is malformed in \"{name}\": {problem}")
    return dict(section)


def _read_manifest() -> _Manifest:
    """The manifest, checked whole (the caller holds the lock): a :class:`ManifestError` if it is
    missing beside stored files or malformed; empty for a new store (no manifest, no stored file)."""
    path = _manifest_path()
    try:
        raw = _read_regular(path)
    except FileNotFoundError:
        stored = [_relative(p) for p in _entries_on_disk() if not _is_bookkeeping(p)]
        if stored:
            raise _manifest_error(f"is missing, but {data_dir()} holds {len(stored)} stored file(s) "
                                  f"({', '.join(stored[:3])}{', ...' if len(stored) > 3 else ''}), "
                                  f"which would all be refused") from None
        return _Manifest({}, {})
    except ResultIntegrityError as error:
        raise _manifest_error(f"cannot be used ({error})") from error
    try:
        manifest = _parse_json(raw)
    except UnicodeDecodeError as error:
        raise _manifest_error(f"is not UTF-8 text ({error})") from error
    except ValueError as error:
        raise _manifest_error(f"is not valid JSON ({error})") from error
    if not isinstance(manifest, dict):
        raise _manifest_error(f"holds a JSON {type(manifest).__name__}, not an object with \"format\" "
                              f"and \"files\"")
    if type(manifest.get("format")) is not int or manifest["format"] != _FORMAT:
        raise _manifest_error(f"has format {manifest.get('format')!r}, expected {_FORMAT}")
    if "files" not in manifest:
        raise _manifest_error("has no \"files\" section")
    return _Manifest(_section(manifest, "files"), _section(manifest, "pending"))


@contextlib.contextmanager
def _manifest_lock(*, shared: bool = False) -> Iterator[None]:
    """Hold the manifest lock: exclusive for a writer (parallel writers never lose each other's
    entries, and no reader sees a write half-done), shared for a reader. A reader of a folder that
    has no lock file and cannot be written reads unlocked: no writer can be at work there either.
    The lock is released when its holder dies, so a SIGKILL never leaves it taken."""
    lock = data_dir() / _LOCK_NAME
    handle = None
    try:
        if not shared:
            lock.parent.mkdir(parents=True, exist_ok=True)
        handle = open(lock, "a")
    except OSError:
        if not shared:
            raise
        with contextlib.suppress(OSError):
            handle = open(lock, "rb")
    if handle is None:
        yield
        return
    with handle:
        fcntl.flock(handle, fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


# --------------------------------------------------------------------------------------------
# files under data/
# --------------------------------------------------------------------------------------------

def _refuse_links(path: Path) -> None:
    """Refuse ``path`` if it, or a folder between it and :func:`data_dir`, is a symbolic link."""
    root = data_dir()
    for part in (path, *path.parents):
        if part == root:
            return
        if part.is_symlink():
            raise ResultIntegrityError(
                f"{part} is a symbolic link (to {os.readlink(part)!r}); every file under {root} must be "
                f"a regular file, so that no name can serve another file's contents: replace the link "
                f"with the file itself, or remove it")


def _read_regular(path: Path) -> bytes:
    """The bytes of ``path``; a :class:`ResultIntegrityError` for a symbolic link or anything that
    is not a regular file (``FileNotFoundError`` if there is nothing at all)."""
    _refuse_links(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError as error:
        if error.errno == errno.ELOOP:  # became a link since _refuse_links looked
            raise ResultIntegrityError(f"{path} is a symbolic link; files under data/ must be regular "
                                       f"files") from error
        raise
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise ResultIntegrityError(f"{path} is not a regular file")
    with os.fdopen(fd, "rb") as handle:
        return handle.read()


def _matches(data: bytes, entries) -> bool:
    return any(len(data) == entry["size"] and sha256_bytes(data) == entry["sha256"] for entry in entries)


def _is_temporary(path: Path) -> bool:
    return path.name.startswith(".") and path.name.endswith(".tmp")


#: Append-only search journals (``data/tuning/*.jsonl``, :mod:`actlib.experiments.tuning`, and
#: the superseded ones kept in its subfolders). They grow with every trial, so they are not listed
#: in the manifest; :func:`verify_manifest` checks instead that each of their lines is a JSON object.
JOURNAL_DIR = "tuning"


def _is_journal(path: Path) -> bool:
    return path.suffix == ".jsonl" and data_dir() / JOURNAL_DIR in path.parents and not path.is_symlink()


def _journal_problem(path: Path) -> str | None:
    """Why the journal at ``path`` is damaged (a line that is not a JSON object), or ``None``.

    An unterminated last line is what a killed append leaves; the next run of the study drops it
    (:func:`actlib.experiments.tuning.run_study`), so it is not a problem here.
    """
    text = path.read_bytes()
    lines = text.split(b"\n")
    complete = lines if text.endswith(b"\n") else lines[:-1]
    for number, line in enumerate(complete, 1):
        if not line.strip():
            continue
        try:
            if not isinstance(json.loads(line), dict):
                return f"line {number} is not a JSON object"
        except (UnicodeDecodeError, json.JSONDecodeError):
            return f"line {number} is not JSON"
    return None


def _is_bookkeeping(path: Path) -> bool:
    """Files under data/ that the manifest does not list: itself, READMEs, the lock, temporaries."""
    return path == _manifest_path() or path.name in ("README.md", _LOCK_NAME) or _is_temporary(path)


def _entries_on_disk() -> list[Path]:
    """Every file and symbolic link below :func:`data_dir`, without following links, sorted."""
    found = []
    for folder, dirs, names in os.walk(data_dir()):
        base = Path(folder)
        found += [base / name for name in dirs if (base / name).is_symlink()]
        found += [base / name for name in names]
    return sorted(found)


def _write_temporary(target: Path, data: bytes) -> Path:
    """Step 1 of a write: ``data`` in a new ``.<target name>.*.tmp`` beside ``target``, fsynced."""
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    temporary = Path(name)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temporary, 0o644)  # mkstemp creates 0600; results are meant to be shared
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return temporary


def _rename(temporary: Path, target: Path) -> None:
    """Move ``temporary`` onto ``target`` and fsync the folder, so the rename is on disk before the
    next step's."""
    os.replace(temporary, target)
    fd = os.open(target.parent, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_manifest(manifest: _Manifest) -> None:
    """Replace the manifest whole (the caller holds the lock); ``pending`` is written only when not
    empty, so a settled manifest has the committed shape."""
    document: dict[str, Any] = {"format": _FORMAT, "files": dict(sorted(manifest.files.items()))}
    if manifest.pending:
        document["pending"] = dict(sorted(manifest.pending.items()))
    target = _manifest_path()
    temporary = _write_temporary(target, _json_bytes(document))
    try:
        _rename(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def _store(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` and register it, in the four steps of the module docstring."""
    relative = _relative(path)
    entry = {"sha256": sha256_bytes(data), "size": len(data)}
    with _manifest_lock():
        manifest = _read_manifest()  # an unusable manifest stops the write before it starts
        path.parent.mkdir(parents=True, exist_ok=True)
        _refuse_links(path.parent)
        temporary = _write_temporary(path, data)                                       # 1
        try:
            _write_manifest(manifest._replace(pending={**manifest.pending, relative: entry}))  # 2
            _rename(temporary, path)                                                   # 3
        except BaseException:
            temporary.unlink(missing_ok=True)  # a pending entry left behind matches no file: harmless
            raise
        pending = {key: value for key, value in manifest.pending.items() if key != relative}
        _write_manifest(_Manifest({**manifest.files, relative: entry}, pending))         # 4
    return path


def _verified_bytes(path: Path, kind: str, name: str, hint: str) -> bytes:
    """The bytes of ``path`` if they match its manifest entry (or pending entry); else a clear error."""
    with _manifest_lock(shared=True):
        manifest = _read_manifest()
        try:
            data = _read_regular(path)
        except FileNotFoundError:
            raise FileNotFoundError(f"{kind} {name!r} not found at {path}; regenerate it with: {hint}") from None
        relative = _relative(path)
        entries = [e for e in (manifest.files.get(relative), manifest.pending.get(relative)) if e is not None]
    if not entries:
        raise ResultIntegrityError(f"{path} has no entry in {_manifest_path()}: it was not written by "
                                   f"actlib.results; regenerate it with: {hint}")
    if not _matches(data, entries):
        raise ResultIntegrityError(f"{path} does not match its sha256 in {_manifest_path()} (edited or "
                                   f"truncated); restore it from git or regenerate it with: {hint}")
    return data


def check_store(*, writable: bool = False) -> list[str]:
    """Check the store before a run, so that nothing is computed that could not be stored.

    Reads the manifest whole (a :class:`ManifestError` with its remedy if it is missing beside
    stored files or malformed). With ``writable``, also runs :func:`clean_stale_temporaries` and
    checks that ``data/`` and ``data/results/`` can be written (a ``PermissionError`` naming the
    folder if not). Returns what the cleaning did.
    """
    if not writable:
        with _manifest_lock(shared=True):
            _read_manifest()
        return []
    notes = clean_stale_temporaries()
    with _manifest_lock():
        for folder in (data_dir(), data_dir() / "results"):
            try:
                folder.mkdir(parents=True, exist_ok=True)
                _write_temporary(folder / "write-check", b"").unlink()
            except OSError as error:
                raise PermissionError(f"{folder} cannot be written ({error.strerror or error}): a run "
                                      f"could not store its results, so none was started") from error
    return notes


def clean_stale_temporaries(*, older_than_s: float = _STALE_AFTER_S) -> list[str]:
    """Remove what killed writes left under ``data/``; returns one line per thing done.

    Under the exclusive lock (so no write of this module is in flight): deletes every ``.*.tmp``
    file last modified at least ``older_than_s`` seconds ago, and settles each pending manifest
    entry: it becomes the ``files`` entry if the file holds those bytes (the write had renamed
    them into place, step 3), and is dropped otherwise (the file still holds the earlier record).
    Either way the record the file holds stays readable. Raises :class:`ManifestError` if the
    manifest is unusable (then nothing is touched).
    """
    notes = []
    with _manifest_lock():
        manifest = _read_manifest()
        now = time.time()
        for path in _entries_on_disk():
            if _is_temporary(path) and not path.is_symlink() and path.is_file() \
                    and now - path.stat().st_mtime >= older_than_s:
                path.unlink()
                notes.append(f"removed {_relative(path)}, the temporary file of an interrupted write")
        if manifest.pending:
            files = dict(manifest.files)
            for relative, entry in manifest.pending.items():
                try:
                    landed = _matches(_read_regular(data_dir() / relative), [entry])
                except (OSError, ResultIntegrityError):
                    landed = False
                if landed:
                    files[relative] = entry
                    notes.append(f"{relative}: completed the registration of an interrupted save")
                else:
                    notes.append(f"{relative}: dropped the pending entry of an interrupted save (the "
                                 f"file holds the earlier record)")
            _write_manifest(_Manifest(files, {}))
    return notes


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------

#: The fields of a stored result record and the JSON types they must have.
_RECORD_FIELDS: dict[str, type | tuple[type, ...]] = {
    "format": int, "name": str, "values": dict, "config": dict, "seeds": list,
    "wall_time_s": (int, float), "command": str, "provenance": dict}


def _record_problem(record, name: str) -> str | None:
    if not isinstance(record, dict):
        return f"it holds a JSON {type(record).__name__}, not an object"
    for field, kind in _RECORD_FIELDS.items():
        if field not in record:
            return f"it has no {field!r}"
        value = record[field]
        if isinstance(value, bool) or not isinstance(value, kind):
            return f"its {field!r} is {type(value).__name__} {value!r:.80}"
    if record["format"] != _FORMAT:
        return f"its format is {record['format']}, expected {_FORMAT}"
    if record["name"] != name:
        return f"it is the record of {record['name']!r}"
    if not all(type(seed) is int for seed in record["seeds"]):
        return f"its seeds {record['seeds']!r:.80} are not all integers"
    if not (math.isfinite(record["wall_time_s"]) and record["wall_time_s"] >= 0):
        return f"its wall_time_s is {record['wall_time_s']}"
    return None


def save_result(name: str, values: Mapping[str, Any], *, config: Mapping[str, Any],
                seeds: Sequence[int], wall_time_s: float, command: str,
                origin: Mapping[str, Any] | None = None) -> Path:
    """Write ``data/results/<name>.json`` and record its sha256 in the manifest, as one step for
    every reader (the module docstring says how; a kill at any point keeps the old or the new record).

    Args:
        name: result name, e.g. ``"ch3_grid2d_acf_seed0"``.
        values: the numbers, a mapping (JSON-serialisable: floats, lists, nested dicts). NaN/Inf
            are refused.
        config: the full configuration that produced them, a JSON-serialisable mapping.
        seeds: seeds used, a sequence of integers (not bools, not floats).
        wall_time_s: wall time of the run, a finite number >= 0.
        command: the command that regenerates this result, a string.
        origin: the :func:`provenance` taken when the run *started* (default: taken now), so a
            commit made while a long run was going is not attributed to it.

    Raises:
        ValueError / TypeError: an argument of the wrong kind, naming it (``values`` or ``config``
            not a mapping, NaN/Inf or a value JSON cannot hold in them, a seed that is not an
            integer, a negative or non-finite ``wall_time_s``, a ``command`` that is not a
            string), before anything is written.
        ManifestError: the manifest is unusable (nothing is written).
    """
    path = result_path(name)
    for field, part in (("values", values), ("config", config)):
        if not isinstance(part, Mapping):
            raise TypeError(f"{field} must be a mapping (a dict); got {type(part).__name__} {part!r:.40}")
        try:
            _json_bytes(dict(part))
        except ValueError as error:
            raise ValueError(f"result {name!r}: {field} must be JSON-serialisable without NaN/Inf: {error}") from error
        except TypeError as error:
            raise TypeError(f"result {name!r}: {field} must be JSON-serialisable: {error}") from error
    if isinstance(seeds, str | bytes | Mapping) or not isinstance(seeds, Sequence | np.ndarray):
        raise TypeError(f"seeds must be a sequence of integers; got {type(seeds).__name__} {seeds!r:.40}")
    seeds = [checks.integer(f"seeds[{i}]", s, wrong_type=TypeError) for i, s in enumerate(seeds)]
    wall_time_s = checks.non_negative("wall_time_s", wall_time_s)
    if not isinstance(command, str):
        raise TypeError(f"command must be a string; got {type(command).__name__} {command!r:.40}")
    record = {"format": _FORMAT, "name": name, "values": dict(values), "config": dict(config),
              "seeds": seeds, "wall_time_s": wall_time_s,
              "command": command, "provenance": dict(origin) if origin is not None else provenance()}
    try:
        data = _json_bytes(record)
    except ValueError as error:
        raise ValueError(f"result {name!r} is not JSON-serialisable without NaN/Inf: {error}") from error
    except TypeError as error:
        raise TypeError(f"result {name!r} is not JSON-serialisable: {error}") from error
    return _store(path, data)


def load_result(name: str, *, regenerate_hint: str | None = None) -> dict[str, Any]:
    """Load and verify ``data/results/<name>.json``.

    Raises:
        FileNotFoundError: no such result (the message says how to regenerate it).
        ResultIntegrityError: the file is not in the manifest, its size/sha256 differ, it is not a
            result record of ``name`` (fields and types), or it is a symbolic link.
        ManifestError: the manifest is missing beside stored files, or malformed.
    """
    hint = regenerate_hint or "python -m actlib.reproduce CHAPTER --mode full"
    path = result_path(name)
    data = _verified_bytes(path, "cached result", name, hint)
    try:
        record = _parse_json(data)
    except ValueError as error:  # UnicodeDecodeError is a ValueError
        raise ResultIntegrityError(f"{path} is registered but is not UTF-8 JSON ({error}); restore it "
                                   f"from git or regenerate it with: {hint}") from error
    problem = _record_problem(record, name)
    if problem is not None:
        raise ResultIntegrityError(f"{path} is registered but is not a result record: {problem}; "
                                   f"restore it from git or regenerate it with: {hint}")
    return record


class Lookup(NamedTuple):
    """What :func:`lookup` found for a run: ``status`` and, unless missing or untrusted, the record.

    ``status``: ``"stored"`` (made with the run's current config hash), ``"stale"`` (made with
    another one, or failing its checksum: then ``record`` is None and ``problem`` says why) or
    ``"missing"`` (never stored).
    """

    name: str
    status: str
    record: dict[str, Any] | None = None
    problem: str | None = None

    @property
    def values(self) -> dict[str, Any] | None:
        """The stored values when the record is current, else None."""
        return self.record["values"] if self.status == "stored" else None


def lookup(run, mode: str) -> Lookup:
    """Whether ``run`` (an :class:`actlib.experiments.protocol.Run`) has a current result in ``mode``.

    Reads ``data/results/<run.result_name(mode)>.json`` and compares its config hash with
    ``run.config_hash``. A record failing its checksum or format is ``"stale"`` (to rerun, never
    trusted). A broken manifest is never a reason to rerun: :class:`ManifestError` propagates.
    """
    name = run.result_name(mode)
    try:
        record = load_result(name)
    except FileNotFoundError:
        return Lookup(name, "missing")
    except ManifestError:
        raise
    except ResultIntegrityError as error:
        return Lookup(name, "stale", problem=str(error))
    current = record.get("config", {}).get("config_hash") == run.config_hash
    return Lookup(name, "stored" if current else "stale", record)


# --------------------------------------------------------------------------------------------
# checkpoints
# --------------------------------------------------------------------------------------------

_META = "__meta__"


def _keyed_leaves(params) -> list[tuple[str, np.ndarray]]:
    import jax

    flat, _ = jax.tree_util.tree_flatten_with_path(params)
    return [(jax.tree_util.keystr(path), np.asarray(leaf)) for path, leaf in flat]


def _keyed_shapes(params) -> list[tuple[str, tuple[tuple[int, ...], np.dtype]]]:
    """``(key path, (shape, dtype))`` of each leaf: arrays, or ``jax.ShapeDtypeStruct`` templates."""
    import jax

    flat, _ = jax.tree_util.tree_flatten_with_path(params)
    return [(jax.tree_util.keystr(path), (tuple(np.shape(leaf)), np.dtype(getattr(leaf, "dtype", np.asarray(leaf).dtype))))
            for path, leaf in flat]


def save_checkpoint(name: str, params, *, config: Mapping[str, Any], command: str,
                    origin: Mapping[str, Any] | None = None) -> Path:
    """Write a parameter pytree to ``data/checkpoints/<name>.npz`` with its sha256 in the manifest
    (as :func:`save_result` writes: a kill keeps the old or the new checkpoint).

    The leaves are stored as plain arrays named by their key paths (``"['encoder']['Dense_0']..."``),
    next to a JSON ``__meta__`` entry holding ``config``, ``command``, the key paths and the
    :func:`provenance` (``origin``, default: now). Nothing is pickled.

    Raises:
        ValueError: ``params`` has no array leaves, or a leaf that is not a finite numeric array
            (``"checkpoint 'x': params['w'] must be a finite numeric array"``); nothing is written.
        ManifestError: the manifest is unusable (nothing is written).
    """
    path = checkpoint_path(name)
    leaves = _keyed_leaves(params)
    if not leaves:
        raise ValueError(f"checkpoint {name!r}: params has no array leaves")
    for key, leaf in leaves:
        if leaf.dtype == object or not np.all(np.isfinite(leaf)):
            raise ValueError(f"checkpoint {name!r}: params{key} must be a finite numeric array")
    meta = {"format": _FORMAT, "name": name, "config": dict(config), "command": command,
            "keys": [key for key, _ in leaves],
            "provenance": dict(origin) if origin is not None else provenance()}
    arrays = {f"leaf_{i:04d}": leaf for i, (_, leaf) in enumerate(leaves)}
    arrays[_META] = np.array(json.dumps(meta, sort_keys=True, allow_nan=False))
    return _store(path, npz_bytes(arrays))


def _checkpoint_meta(path: Path, arrays: dict[str, np.ndarray], hint: str) -> dict[str, Any]:
    """The ``__meta__`` record of a verified checkpoint (removed from ``arrays``), checked."""
    problem, meta = None, None
    raw = arrays.pop(_META, None)
    if raw is None or raw.shape != () or raw.dtype.kind != "U":
        problem = "it has no __meta__ text"
    else:
        try:
            meta = _parse_json(str(raw).encode("utf-8"))
        except ValueError as error:
            problem = f"its __meta__ is not JSON ({error})"
    if problem is None:
        if not isinstance(meta, dict) or not isinstance(meta.get("config"), dict) \
                or not isinstance(meta.get("keys"), list) or not all(isinstance(k, str) for k in meta["keys"]):
            problem = "its __meta__ is not an object with a config and a list of key paths"
        elif set(arrays) != {f"leaf_{i:04d}" for i in range(len(meta["keys"]))}:
            problem = f"it holds arrays {sorted(arrays)} for {len(meta['keys'])} key paths"
    if problem is not None:
        raise ResultIntegrityError(f"{path} is registered but is not a checkpoint: {problem}; restore it "
                                   f"from git or regenerate it with: {hint}")
    return meta


def load_checkpoint(name: str, like, *, regenerate_hint: str | None = None) -> tuple[Any, dict[str, Any]]:
    """Load and verify ``data/checkpoints/<name>.npz`` into the structure of ``like``.

    Args:
        like: a parameter pytree of the model the checkpoint belongs to (e.g. ``method.init(key)``,
            or only its shapes, ``jax.eval_shape(method.init, key)``), or a function of the stored
            ``__meta__`` record returning one (when the model's shape depends on the stored
            config); its key paths, shapes and dtypes must match exactly.

    Returns:
        ``(params, meta)``: the stored parameters as a pytree shaped like ``like``, and the
        ``__meta__`` record (config, command, provenance).

    Raises:
        FileNotFoundError, ResultIntegrityError: as :func:`load_result` (the record: a JSON
            ``__meta__`` object with the key paths, and one array per key path).
        ValueError: the checkpoint belongs to a different model than ``like`` (key paths, shapes or
            dtypes differ; the message names ``like``).
    """
    import jax

    hint = regenerate_hint or "python -m actlib.reproduce CHAPTER --mode full"
    path = checkpoint_path(name)
    arrays = load_npz(io.BytesIO(_verified_bytes(path, "checkpoint", name, hint)))
    meta = _checkpoint_meta(path, arrays, hint)
    if callable(like):
        like = like(meta)
    expected = _keyed_shapes(like)
    if meta["keys"] != [key for key, _ in expected]:
        raise ValueError(f"checkpoint {name!r} holds parameters {meta['keys']}, but like (the model "
                         f"given) has {[key for key, _ in expected]}")
    leaves = []
    for i, (key, (shape, dtype)) in enumerate(expected):
        stored = arrays[f"leaf_{i:04d}"]
        if stored.shape != shape or stored.dtype != dtype:
            raise ValueError(f"checkpoint {name!r}: {key} is {stored.dtype}{list(stored.shape)}, but like "
                             f"(the model given) expects {dtype}{list(shape)}")
        leaves.append(stored)
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(like), leaves), meta


# --------------------------------------------------------------------------------------------
# the whole folder
# --------------------------------------------------------------------------------------------

def _file_problem(path: Path, entries) -> str | None:
    """Why the file at ``path`` does not match one of ``entries`` (None: it matches)."""
    try:
        data = _read_regular(path)
    except FileNotFoundError:
        return "listed in the manifest but missing"
    except ResultIntegrityError as error:
        return str(error)
    return None if _matches(data, entries) else "sha256 or size differs from the manifest"


def verify_manifest() -> list[str]:
    """Problems found checking every manifest entry and every file under ``data/`` (empty: all good).

    Besides files that are missing, differ or are not listed, it reports symbolic links, and what a
    killed write left behind (temporary files, pending entries): :func:`clean_stale_temporaries`
    clears those, and ``python -m actlib.reproduce`` runs it before a run. Raises
    :class:`ManifestError` if the manifest itself is unusable.
    """
    problems = []
    with _manifest_lock(shared=True):
        manifest = _read_manifest()
        for relative, entry in manifest.files.items():
            problem = _file_problem(data_dir() / relative, [entry])
            if problem is not None and relative in manifest.pending \
                    and _file_problem(data_dir() / relative, [manifest.pending[relative]]) is None:
                problem = ("stored by a save that was interrupted before its registration was "
                           "complete; clean_stale_temporaries() completes it")
            if problem is not None:
                problems.append(f"{relative}: {problem}")
        for relative in manifest.pending:
            if relative not in manifest.files:
                problems.append(f"{relative}: pending entry of an interrupted save; "
                                f"clean_stale_temporaries() settles it")
        for path in _entries_on_disk():
            relative = _relative(path)
            if path.is_symlink() and relative not in manifest.files:
                problems.append(f"{relative}: is a symbolic link (to {os.readlink(path)!r}), refused")
            elif _is_temporary(path):
                problems.append(f"{relative}: temporary file of an interrupted write; "
                                f"clean_stale_temporaries() removes it")
            elif _is_journal(path):
                problem = _journal_problem(path)
                if problem is not None:
                    problems.append(f"{relative}: search journal damaged: {problem}")
            elif not _is_bookkeeping(path) and relative not in manifest.files:
                problems.append(f"{relative}: present but not in the manifest")
    return problems
