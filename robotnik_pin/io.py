"""Atomic output files: a failed run never leaves half a file nor clobbers a good one."""

from __future__ import annotations

import contextlib
import os
import tempfile
import tomllib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from .exceptions import OutputError

__all__ = [
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_with",
    "parse_toml",
    "prepare_output_dir",
    "read_toml",
]

#: Prefix of the probe file :func:`prepare_output_dir` creates (and removes) to test a folder.
_PROBE_PREFIX = ".robotnik-probe-"


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success it replaces ``target`` atomically.

    On any exception the temporary file is removed and ``target`` is left as it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o644)
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_text(target: str | Path, text: str) -> Path:
    """Write ``text`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_text(text)
    return Path(target)


def atomic_write_bytes(target: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)
    return Path(target)


def atomic_write_with(target: str | Path, writer: Callable[[Path], None]) -> Path:
    """Call ``writer(tmp_path)`` and move the result onto ``target`` atomically."""
    with atomic_path(target) as tmp:
        writer(tmp)
    return Path(target)


def read_toml(path: str | Path, error: Callable[[str], Exception]) -> dict[str, Any]:
    """Read a UTF-8 TOML file; failures raise ``error(message)`` (the caller's own type).

    Args:
        path: The file.
        error: Builds the exception from a message ("cannot read file (…)", "not UTF-8 text
            (…)", "malformed TOML: …"); it carries the caller's context (source, key).
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"cannot read file ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise error(f"not UTF-8 text ({exc.reason})") from None
    return parse_toml(text, error)


def parse_toml(text: str, error: Callable[[str], Exception]) -> dict[str, Any]:
    """Parse TOML text; a syntax error raises ``error("malformed TOML: …")``.

    A UTF-8 byte-order mark at the start (which some Windows editors write) is ignored: TOML
    forbids it, but it carries no content.
    """
    if text.startswith("\ufeff"):
        text = text[1:]
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"malformed TOML: {exc}") from None


def prepare_output_dir(path: str | Path, option: str = "--out",
                       files: Iterable[str] = ()) -> Path:
    """Make sure outputs can be written into the folder ``path``, before anything is computed.

    Creates the folder (and its parents) if missing, then checks that it is a directory the
    process may write into: with :func:`os.access` and by actually creating and removing a probe
    file (``.robotnik-probe-*``), since the permission bits do not tell the whole story (root
    ignores them; read-only mounts and pseudo file systems such as ``/proc`` refuse anyway).
    Finally checks that none of the output ``files`` is an existing directory, which the atomic
    replace could not overwrite.

    Args:
        path: The output folder.
        option: The option or key that named it, for the message (``"--out"``, ``"-o"``).
        files: Names of the files the run will write into the folder (e.g. ``"case_A.png"``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputError: the path exists and is not a directory, a parent is not a directory, the
            folder cannot be created or written, or an output file name is taken by a directory.
    """
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise OutputError("exists and is not a directory", path=folder, option=option)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise OutputError("cannot create the folder: a parent is not a directory", path=folder,
                          option=option) from None
    except OSError as exc:
        raise OutputError(f"cannot create the folder ({exc.strerror or exc})", path=folder,
                          option=option) from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError("the folder is not writable (permission denied)", path=folder,
                          option=option)
    try:
        fd, probe = tempfile.mkstemp(prefix=_PROBE_PREFIX, dir=folder)
    except OSError as exc:
        raise OutputError(f"the folder is not writable ({exc.strerror or exc})", path=folder,
                          option=option) from None
    os.close(fd)
    os.unlink(probe)
    for name in files:
        target = folder / name
        if target.is_dir():
            raise OutputError("is a directory; the output file cannot replace it", path=target,
                              option=option)
    return folder
