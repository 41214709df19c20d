"""Atomic output files and the ``manifest.json`` of an output folder.

Every file is written under a temporary name in its destination folder (``.partial-<name>``)
and renamed into place with :func:`os.replace`, so a reader sees either the old file or the
complete new one, never a truncated file. A folder's ``manifest.json`` is written last: it
records the status, the command, package versions and every file with its size and SHA-256,
so a folder whose manifest is missing, says ``"running"``, or lists files that differ from what
is on disk is recognisably incomplete.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, Literal

import numpy as np

from pa10_gym.errors import ConfigurationError

__all__ = [
    "MANIFEST",
    "PARTIAL_PREFIX",
    "OutputError",
    "atomic_write",
    "check_output_folder",
    "file_entry",
    "json_ready",
    "read_config_file",
    "read_manifest",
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
    """Write ``arrays`` as an uncompressed ``.npz`` atomically to ``path`` (``path`` should end in ``.npz``)."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return write_bytes(path, buffer.getvalue())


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


def _versions() -> dict[str, str]:
    import importlib.metadata

    versions = {"python": platform.python_version()}
    for name in ("pa10-gym", "numpy", "gymnasium", "stable-baselines3", "torch"):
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
        files: the files to list, relative to ``folder`` or absolute inside it (default: every file
            under ``folder`` but the manifest and temporary files).
        extra: further JSON-ready entries.

    Returns:
        The manifest's path.
    """
    folder = Path(folder)
    if status not in ("complete", "running"):
        raise ConfigurationError(f"status must be 'complete' or 'running', got {status!r}")
    if files is None:
        paths = sorted(
            p for p in folder.rglob("*") if p.is_file() and p.name != MANIFEST and not p.name.startswith(PARTIAL_PREFIX)
        )
    else:
        paths = sorted({(folder / p) if not Path(p).is_absolute() else Path(p) for p in files})
    data = {
        "status": status,
        "command": command if command is not None else " ".join(sys.argv),
        "written_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "versions": _versions(),
        "files": [file_entry(p, folder) for p in paths],
        **(extra or {}),
    }
    return write_json(folder / MANIFEST, data)


def read_manifest(folder: str | Path) -> dict[str, Any] | None:
    """The manifest of ``folder``, or ``None`` if it has none."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise OutputError(f"{path} must hold valid JSON: {error}") from error
    if not isinstance(data, dict):
        raise OutputError(f"{path} must hold a JSON object, got {type(data).__name__}")
    return data


def read_config_file(path: str | Path, what: str, syntax: Literal["json", "toml"] = "json") -> Any:
    """The parsed content of a configuration file: what every configuration reader starts from.

    Args:
        path: the file.
        what: what the file is, for the messages (e.g. ``"study config"``).
        syntax: ``"json"`` or ``"toml"``.

    Raises:
        ConfigurationError: ``"<what> <path> does not exist"``, or ``"<what> <path> must hold
            valid JSON: ..."`` (or TOML) for a file that is not UTF-8 text in that syntax.
    """
    if syntax not in ("json", "toml"):
        raise ConfigurationError(f"syntax must be 'json' or 'toml', got {syntax!r}")
    path = Path(path)
    name = syntax.upper()
    try:
        text = path.read_text()
    except FileNotFoundError as error:
        raise ConfigurationError(f"{what} {path} does not exist") from error
    except UnicodeDecodeError as error:
        raise ConfigurationError(f"{what} {path} must hold valid {name}: {error}") from error
    if syntax == "json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as error:
            raise ConfigurationError(f"{what} {path} must hold valid {name}: {error}") from error
    import tomllib  # Python >= 3.11, only where a TOML file is read

    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ConfigurationError(f"{what} {path} must hold valid {name}: {error}") from error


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
