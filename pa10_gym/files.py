"""Atomic output files, the ``manifest.json`` and the lock of an output folder, and the configuration reader.

Every file is written under a temporary name in its destination folder (``.partial-<name>``)
and renamed into place with :func:`os.replace`, so a reader sees either the old file or the
complete new one, never a truncated file. A folder's ``manifest.json`` is written last: it
records the status, the command, package versions and every file with its size and SHA-256,
so a folder whose manifest is missing, says ``"running"``, or lists files that differ from what
is on disk is recognisably incomplete.

A command that writes into an output folder holds the folder's lock (:func:`output_lock`) while
it does: a second writer is refused at once, naming the holder, so two runs never mix their files
in one folder. The lock is the kernel's advisory ``flock`` on :data:`LOCK`, so it dies with its
process: the file a killed writer leaves behind is stale and the next writer takes it over.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import platform
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np

from pa10_gym.errors import ConfigurationError

__all__ = [
    "LOCK",
    "MANIFEST",
    "MANIFEST_PACKAGES",
    "MAX_CONFIG_BYTES",
    "MAX_CONFIG_DEPTH",
    "MAX_CONFIG_INTEGER",
    "MAX_MANIFEST_BYTES",
    "PARTIAL_PREFIX",
    "OutputError",
    "atomic_write",
    "check_output_folder",
    "file_entry",
    "json_ready",
    "output_lock",
    "package_versions",
    "read_config_file",
    "read_manifest",
    "read_npz",
    "write_bytes",
    "write_figure",
    "write_json",
    "write_manifest",
    "write_npz",
    "write_text",
]

#: Name of the manifest of an output folder.
MANIFEST = "manifest.json"
#: Prefix of the temporary name a file is written under before it is renamed into place.
PARTIAL_PREFIX = ".partial-"
#: Name of the lock file of an output folder (:func:`output_lock`); never listed in a manifest.
LOCK = ".pa10-gym.lock"


class OutputError(ConfigurationError):
    """An output destination cannot be used (not a folder, not writable, or holding an unrelated run)."""


def atomic_write(path: str | Path, write: Callable[[Path], Any]) -> Path:
    """Call ``write(temporary)`` for a temporary file next to ``path``, then rename it to ``path``.

    The temporary name keeps ``path``'s suffix (``.partial-<name>``), so writers that append a
    suffix when it is missing (``numpy.savez``, ``matplotlib``) write exactly there. On any error
    the temporary file is removed and ``path`` is left as it was.

    Returns:
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f"{PARTIAL_PREFIX}{path.name}")
    try:
        write(temporary)
        with open(temporary, "rb") as handle:
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    finally:
        if temporary.exists():
            temporary.unlink()
    return path


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` atomically to ``path``."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) atomically to ``path``."""
    return write_bytes(path, text.encode("utf-8"))


def json_ready(value: Any) -> Any:
    """``value`` with numpy values as Python ones and non-finite floats as ``"nan"``, ``"inf"``, ``"-inf"``."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        if np.isnan(v):
            return "nan"
        return v if np.isfinite(v) else ("inf" if v > 0 else "-inf")
    return value


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON (see :func:`json_ready`) atomically to ``path``."""
    return write_text(path, json.dumps(json_ready(data), indent=2) + "\n")


def write_npz(path: str | Path, **arrays: Any) -> Path:
    """Write ``arrays`` as an uncompressed ``.npz`` atomically to ``path`` (``path`` should end in ``.npz``).

    numpy writes straight into the temporary file (no copy in memory: a 9 GB replay buffer costs 9 GB once).
    """
    path = Path(path)
    if path.suffix != ".npz":
        raise ConfigurationError(f"path must end in .npz, got {path}")
    return atomic_write(path, lambda tmp: np.savez(tmp, **arrays))


def write_figure(path: str | Path, figure, **savefig_kwargs: Any) -> Path:
    """Save a matplotlib ``figure`` atomically to ``path`` (format from ``path``'s suffix)."""
    path = Path(path)
    fmt = savefig_kwargs.pop("format", path.suffix.lstrip(".") or None)
    return atomic_write(path, lambda tmp: figure.savefig(tmp, format=fmt, **savefig_kwargs))


def file_entry(path: Path, root: Path) -> dict[str, Any]:
    """``{"path", "bytes", "sha256"}`` of the file ``path``, its path relative to ``root``."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return {"path": path.relative_to(root).as_posix(), "bytes": path.stat().st_size, "sha256": digest.hexdigest()}


#: The packages whose versions a manifest records (:func:`write_manifest`).
MANIFEST_PACKAGES = ("pa10-gym", "numpy", "gymnasium", "stable-baselines3", "torch")


def package_versions(names: Iterable[str]) -> dict[str, str]:
    """``{"python": version, name: version, ...}`` of the installed distributions ``names`` (those not
    installed are left out)."""
    import importlib.metadata

    versions = {"python": platform.python_version()}
    for name in names:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return versions


def write_manifest(
    folder: str | Path,
    *,
    status: str,
    command: str | None = None,
    files: Iterable[str | Path] | None = None,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write ``folder/manifest.json`` (atomically; call it after every other file of the folder).

    Args:
        folder: the output folder.
        status: ``"complete"`` when every output is written, ``"running"`` while it is not.
        command: the command line that produced the folder (default: ``sys.argv``).
        files: the files to list, relative to ``folder`` (not to the working folder: ``"a.csv"`` for
            ``folder/a.csv``) or absolute inside it (default: every file under ``folder`` but the
            manifest and temporary files).
        extra: further JSON-ready entries.

    Returns:
        The manifest's path.

    Raises:
        ConfigurationError: for a status other than the two, or a file outside ``folder``.
    """
    given = Path(folder)
    folder = given.absolute()  # a relative folder and the working folder's files inside it name the same files
    if status not in ("complete", "running"):
        raise ConfigurationError(f"status must be 'complete' or 'running', got {status!r}")
    if files is None:
        paths = sorted(
            p
            for p in folder.rglob("*")
            if p.is_file() and p.name not in (MANIFEST, LOCK) and not p.name.startswith(PARTIAL_PREFIX)
        )
    else:
        paths = sorted({Path(os.path.normpath(folder / p)) for p in files})  # an absolute p stays itself
        outside = [str(p) for p in paths if not p.is_relative_to(folder)]
        if outside:
            raise ConfigurationError(
                f"files of the manifest of {given} must lie inside it (relative to it, or absolute), got {outside[:3]}"
            )
    data = {
        "status": status,
        "command": command if command is not None else " ".join(sys.argv),
        "written_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "versions": package_versions(MANIFEST_PACKAGES),
        "files": [file_entry(p, folder) for p in paths],
        **(extra or {}),
    }
    return write_json(given / MANIFEST, data)


def read_manifest(folder: str | Path) -> dict[str, Any] | None:
    """The manifest of ``folder``, or ``None`` if it has none."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return None
    try:
        data = read_config_file(path, "manifest", max_bytes=MAX_MANIFEST_BYTES)
    except ConfigurationError as error:
        raise OutputError(str(error)) from error
    if not isinstance(data, dict):
        raise OutputError(f"{path} must hold a JSON object, got {type(data).__name__}")
    return data


#: Largest configuration file [bytes] (the study file and a run's ``config.json`` are a few kB);
#: :func:`read_config_file` reads at most one byte more, so ``/dev/zero`` or a 10 GB file costs 1 MiB.
MAX_CONFIG_BYTES = 1024 * 1024
#: Largest manifest [bytes] (about 150 bytes a file: 400,000 files).
MAX_MANIFEST_BYTES = 64 * 1024 * 1024
#: Deepest nesting of lists and tables in a configuration file (the project's files nest 3 deep).
MAX_CONFIG_DEPTH = 32
#: Largest magnitude of an integer in a configuration file: a signed 64-bit integer; beyond it a
#: value overflows every float or array conversion downstream.
MAX_CONFIG_INTEGER = 2**63 - 1


def _check_values(value: Any, where: str, describe: Callable[[str], str]) -> None:
    """Refuse nesting deeper than :data:`MAX_CONFIG_DEPTH`, huge integers and non-finite numbers (iteratively)."""
    stack = [(value, where, 1)]  # depth: the containers an item is, or is inside
    while stack:
        item, key, depth = stack.pop()
        if isinstance(item, (dict, list)) and depth > MAX_CONFIG_DEPTH:
            raise ConfigurationError(describe(f"nests deeper than {MAX_CONFIG_DEPTH} levels (cap) at {key}"))
        if isinstance(item, dict):
            stack += [(v, f"{key}.{k}" if key else str(k), depth + 1) for k, v in item.items()]
        elif isinstance(item, list):
            stack += [(v, f"{key}[{i}]", depth + 1) for i, v in enumerate(item)]
        elif isinstance(item, bool):
            continue
        elif isinstance(item, int) and abs(item) > MAX_CONFIG_INTEGER:
            digits = len(str(abs(item)))
            raise ConfigurationError(describe(f"holds at {key} an integer of {digits} digits, beyond +-(2^63 - 1)"))
        elif isinstance(item, float) and not math.isfinite(item):
            raise ConfigurationError(describe(f"holds at {key} the non-finite number {item!r}"))


def read_config_file(
    path: str | Path, what: str, syntax: Literal["json", "toml"] = "json", max_bytes: int = MAX_CONFIG_BYTES
) -> Any:
    """The parsed content of a configuration file: what every configuration reader starts from.

    The file is read with caps: at most ``max_bytes`` (:data:`MAX_CONFIG_BYTES`), nesting at most
    :data:`MAX_CONFIG_DEPTH` deep, integers within :data:`MAX_CONFIG_INTEGER`, numbers finite
    (``NaN``, ``Infinity`` or ``1e400``, which JSON's and TOML's readers turn into ``inf``, are refused).

    Args:
        path: the file.
        what: what the file is, for the messages (e.g. ``"study config"``).
        syntax: ``"json"`` or ``"toml"``.
        max_bytes: the file's size cap [bytes].

    Raises:
        ConfigurationError: ``"<what> <path> does not exist"``, ``"<what> <path> must hold
            valid JSON: ..."`` (or TOML) for a file that is not UTF-8 text in that syntax, or
            ``"<what> <path> ..."`` naming the cap it exceeds and where.
    """
    if syntax not in ("json", "toml"):
        raise ConfigurationError(f"syntax must be 'json' or 'toml', got {syntax!r}")
    path = Path(path)
    name = syntax.upper()

    def describe(problem: str) -> str:
        return f"{what} {path} {problem}"

    try:
        with open(path, "rb") as handle:
            data = handle.read(max_bytes + 1)
    except FileNotFoundError as error:
        raise ConfigurationError(describe("does not exist")) from error
    except IsADirectoryError as error:
        raise ConfigurationError(describe("must be a file, got a folder")) from error
    except OSError as error:
        raise ConfigurationError(describe(f"cannot be read ({error.strerror or error})")) from error
    if len(data) > max_bytes:
        raise ConfigurationError(describe(f"is over the cap of {max_bytes} bytes"))
    try:
        text = data.decode("utf-8")
        if syntax == "json":
            parsed = json.loads(text)
        else:
            import tomllib  # Python >= 3.11, only where a TOML file is read

            parsed = tomllib.loads(text)
    except RecursionError:
        raise ConfigurationError(describe(f"nests deeper than {MAX_CONFIG_DEPTH} levels (cap)")) from None
    except ValueError as error:  # JSONDecodeError, TOMLDecodeError, UnicodeDecodeError, over 4300 digits
        raise ConfigurationError(describe(f"must hold valid {name}: {error}")) from error
    _check_values(parsed, "", describe)
    return parsed


def read_npz(
    path: str | Path,
    what: str,
    max_bytes: int | dict[str, int],
    names: Iterable[str] | None = None,
    optional: Iterable[str] = (),
) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` read as untrusted data: no pickles, every entry's size capped before it is read.

    Args:
        path: the file.
        what: what the file is, for the messages (e.g. ``"checkpoint state"``).
        max_bytes: the most bytes an entry may decompress to, one cap or one per entry name.
        names: the entries the file must hold (``None``: any).
        optional: entries it may hold beyond ``names``.

    Returns:
        ``{name: array}``.

    Raises:
        ConfigurationError: naming the file and the entry: a missing or unreadable file, other
            entries than ``names``, an entry over its cap (from its declared size: nothing is
            decompressed beyond it), or an entry that is not a plain array (an object array).
    """
    import zipfile

    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            sizes = {info.filename: info.file_size for info in archive.infolist()}
            duplicated = len(sizes) != len(archive.infolist())
    except FileNotFoundError as error:
        raise ConfigurationError(f"{what} {path} does not exist") from error
    except (OSError, zipfile.BadZipFile) as error:
        raise ConfigurationError(f"{what} {path} is not an .npz archive ({error})") from error
    keys = {name.removesuffix(".npy"): size for name, size in sizes.items()}
    if duplicated or any(not name.endswith(".npy") for name in sizes):
        raise ConfigurationError(f"{what} {path} must hold only .npy entries, once each, got {sorted(sizes)}")
    if names is not None:
        required, allowed = set(names), set(names) | set(optional)
        if not required <= set(keys) <= allowed:
            expected = (
                f"exactly {sorted(required)}"
                if allowed == required
                else f"{sorted(required)} (and {sorted(allowed - required)})"
            )
            raise ConfigurationError(f"{what} {path} must hold {expected}, got {sorted(keys)}")
    for key, size in keys.items():
        cap = max_bytes if isinstance(max_bytes, int) else max_bytes.get(key, 0)
        if size > cap:
            raise ConfigurationError(
                f"{what} {path}: entry {key!r} decompresses to {size} bytes, over the cap of {cap} bytes"
            )
    arrays: dict[str, np.ndarray] = {}
    try:
        with np.load(path, allow_pickle=False) as data:
            for key in keys:
                try:
                    arrays[key] = data[key]
                except ValueError as error:  # an object array: a pickle
                    raise ConfigurationError(f"{what} {path}: entry {key!r} is not a plain array ({error})") from error
    except (OSError, EOFError, zipfile.BadZipFile) as error:
        raise ConfigurationError(f"{what} {path} is not readable ({error})") from error
    return arrays


def check_output_folder(folder: str | Path, name: str = "out") -> Path:
    """Make sure ``folder`` can receive outputs before anything is computed: create it, test a write.

    Args:
        folder: the destination folder.
        name: the option that gave it, for the error message (e.g. ``"--out"``).

    Raises:
        OutputError: if ``folder`` is a file, cannot be created, or is not writable.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{name} must be a folder, got the existing file {folder}")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f"{PARTIAL_PREFIX}write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as error:
        raise OutputError(f"{name} must be a writable folder, got {folder} ({error.strerror or error})") from error
    return folder


def _holder(descriptor: int) -> str:
    """What the lock file open at ``descriptor`` says about its holder (pid, host, command, start)."""
    try:
        os.lseek(descriptor, 0, os.SEEK_SET)
        data = json.loads(os.read(descriptor, 4096) or b"{}")
        return f"pid {data['pid']} on {data['host']} since {data['since']}: {data['command']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "a process that has not written its name yet"


@contextlib.contextmanager
def output_lock(folder: str | Path, name: str = "out", command: str | None = None) -> Iterator[Path]:
    """Hold the lock of the output folder ``folder`` while the ``with`` block writes into it.

    The folder is checked and created first (:func:`check_output_folder`). The lock is an exclusive,
    non-blocking ``flock`` on ``folder/.pa10-gym.lock`` (:data:`LOCK`), which records the holder's pid,
    host, command and start time; it is released and the file removed when the block ends, however
    it ends. The kernel drops the ``flock`` of a process that dies, so a lock file left by a killed
    writer is stale: the next writer takes it over. Only one holder per folder, also within one
    process (a second ``output_lock`` of a held folder is refused like another process's).

    Args:
        folder: the output folder.
        name: the option that gave it, for the message (e.g. ``"--out"``).
        command: the holder's command line, for the message a second writer gets (default: ``sys.argv``).

    Yields:
        ``folder`` as a ``Path``.

    Raises:
        OutputError: ``"<name> <folder> is in use by pid N on HOST since T: COMMAND; ..."`` while
            another writer holds the folder, or if ``folder`` cannot be a writable folder.
    """
    import fcntl  # POSIX; only where an output folder is locked

    folder = check_output_folder(folder, name)
    path = folder / LOCK
    while True:
        descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(descriptor)
            os.close(descriptor)
            raise OutputError(
                f"{name} {folder} is in use by {holder}; wait until it ends, or choose another {name}"
            ) from None
        try:
            current = os.stat(path).st_ino
        except FileNotFoundError:
            current = None
        if current == os.fstat(descriptor).st_ino:
            break
        os.close(descriptor)  # the holder released and removed the file between our open and our flock
    record = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "command": command if command is not None else " ".join(sys.argv),
    }
    os.ftruncate(descriptor, 0)
    os.write(descriptor, json.dumps(record).encode())
    try:
        yield folder
    finally:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()  # while still held: a writer that opened this file before finds it gone and retries
        os.close(descriptor)  # releases the flock
