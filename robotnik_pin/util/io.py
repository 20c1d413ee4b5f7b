"""Atomic output files and atomic groups of them: a failed or killed run never leaves half a file,
never clobbers a good one, and never leaves a new file of a run beside an old file of the same run.

- :func:`atomic_path` (one file): a temporary file beside the target, named
  ``.<name>.robotnik-<pid>.XXXXXXXX.tmp``, then ``os.replace``.
- :class:`OutputGroup` (the files of one run): every file is written into a hidden staging folder
  ``.robotnik-stage.<pid>.XXXXXXXX`` inside the output folder. On success a commit marker
  (``COMMIT.json``, the list of the files, written atomically) is put into the stage, then the
  files are moved into place (renames within one file system) and the stage is removed.
- :func:`clean_stale` (run by every group and every :func:`atomic_path` in its folder first):
  a stage left by a dead process is rolled forward when it holds its commit marker (the moves are
  finished) and deleted otherwise; temporary files of dead processes are deleted (also the older
  ``.<name>.XXXXXXXX.tmp`` files of our outputs). Files of a live process (its pid is running and
  started before the file was last modified) are never touched.

See docs/outputs.md.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import tomllib
import warnings
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from robotnik_pin.exceptions import OutputError

__all__ = [
    "COMMIT_MARKER",
    "STAGE_PREFIX",
    "OutputGroup",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_with",
    "clean_stale",
    "parse_toml",
    "prepare_output_dir",
    "read_toml",
]

#: Prefix of the probe file :func:`prepare_output_dir` creates (and removes) to test a folder.
_PROBE_PREFIX = ".robotnik-probe-"
#: Name prefix of the staging folders (then ``<pid>.<8 random characters>``).
STAGE_PREFIX = ".robotnik-stage."
#: The commit marker in a staging folder: its files are complete and must be moved into place.
COMMIT_MARKER = "COMMIT.json"
_RANDOM = r"[A-Za-z0-9_]{8}"
_STAGE_RE = re.compile(rf"^{re.escape(STAGE_PREFIX)}(?P<pid>\d+)\.{_RANDOM}$")
_TEMP_RE = re.compile(rf"^\.(?P<name>.+)\.robotnik-(?P<pid>\d+)\.{_RANDOM}\.tmp$")
#: Temporary files of earlier versions (``tempfile.mkstemp(prefix=".<name>.", suffix=".tmp")``),
#: recognised only for the kinds of file the package writes.
_OLD_TEMP_RE = re.compile(
    r"^\.(?P<name>.+\.(csv|png|parquet|json|urdf|html|txt))\.[a-z0-9_]{8}\.tmp$")
#: Stages and temporary files this process is using now (absolute paths).
_ACTIVE: set[str] = set()


def _proc_start_time(pid: int) -> float | None:
    """Start time of process ``pid`` (s since the epoch) from /proc, or ``None`` if unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        boot = next(float(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines()
                    if line.startswith("btime "))
        fields = stat[stat.rindex(")") + 2:].split()
        if fields[0] == "Z":  # a zombie: dead, not yet reaped
            return float("inf")
        return boot + int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def _owner_alive(pid: int, path: Path) -> bool:
    """Whether the file or stage ``path`` may belong to a live process ``pid``.

    Our own pid: only what this process registered. Another pid: the process exists and it did not
    start after ``path`` was last modified (a pid reused by a later process is not the owner).
    """
    if pid == os.getpid():
        return str(path.resolve()) in _ACTIVE
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    except (OverflowError, OSError):
        return False
    start = _proc_start_time(pid)
    if start is None:
        return True
    try:
        mtime = path.lstat().st_mtime
    except OSError:
        return False
    return start <= mtime + 1.0


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _fsync_file(path: Path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def _roll_forward(stage: Path, folder: Path, names: list[str]) -> None:
    """Move the staged files still in ``stage`` onto their targets in ``folder``."""
    for name in names:
        src = stage / name
        if src.exists():
            os.replace(src, folder / name)
    _fsync_dir(folder)


def _read_marker(stage: Path) -> list[str] | None:
    """The file names of a committed stage, or ``None`` if it holds no valid commit marker."""
    try:
        data = json.loads((stage / COMMIT_MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, list) or not all(isinstance(f, str) and _plain_name(f) for f in files):
        return None
    return files


def _plain_name(name: str) -> bool:
    return bool(name) and name not in (".", "..") and "/" not in name and os.sep not in name \
        and "\0" not in name


def clean_stale(folder: str | Path) -> list[Path]:
    """Finish or remove what dead runs left in ``folder``; leave live runs' files alone.

    A staging folder of a dead process is rolled forward when it holds its commit marker (its
    files are moved into place, so the group appears whole) and deleted otherwise (the group
    never appears). Temporary files of dead processes are deleted. Errors are not raised: what
    cannot be cleaned now is left for a later run, with a warning.

    Args:
        folder: The output folder (not recursive).

    Returns:
        The stages and temporary files handled (their former paths).
    """
    folder = Path(folder)
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return []
    handled: list[Path] = []
    for entry in entries:
        path = Path(entry.path)
        try:
            m = _STAGE_RE.match(entry.name)
            if m and entry.is_dir(follow_symlinks=False):
                if _owner_alive(int(m["pid"]), path):
                    continue
                names = _read_marker(path)
                if names is not None:
                    _roll_forward(path, folder, names)
                shutil.rmtree(path)
                handled.append(path)
                continue
            m = _TEMP_RE.match(entry.name)
            if m and entry.is_file(follow_symlinks=False):
                if not _owner_alive(int(m["pid"]), path):
                    path.unlink()
                    handled.append(path)
                continue
            if _OLD_TEMP_RE.match(entry.name) and entry.is_file(follow_symlinks=False):
                path.unlink()
                handled.append(path)
        except OSError as exc:
            warnings.warn(f"{path}: cannot clean up a stale output ({exc.strerror or exc})",
                          RuntimeWarning, stacklevel=2)
    return handled


@contextlib.contextmanager
def atomic_path(target: str | Path, *, clean: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success it replaces ``target`` atomically.

    The temporary file is ``.<name>.robotnik-<pid>.XXXXXXXX.tmp`` in the target's folder (so that
    the final ``os.replace`` is a rename); stale ones of dead processes are removed first
    (:func:`clean_stale`; ``clean=False`` skips that scan, for a writer of many files into one
    folder that has cleaned it once itself). On any exception the temporary file is removed and
    ``target`` is left as it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    if clean:
        clean_stale(target.parent)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.robotnik-{os.getpid()}.", suffix=".tmp",
                               dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    key = str(tmp_path.resolve())
    _ACTIVE.add(key)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o644)
        os.replace(tmp_path, target)
    finally:
        _ACTIVE.discard(key)
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_text(target: str | Path, text: str, *, clean: bool = True) -> Path:
    """Write ``text`` to ``target`` atomically (``clean``: as :func:`atomic_path`)."""
    with atomic_path(target, clean=clean) as tmp:
        tmp.write_text(text)
    return Path(target)


def atomic_write_bytes(target: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)
    return Path(target)


def atomic_write_with(target: str | Path, writer: Callable[[Path], None], *,
                      clean: bool = True) -> Path:
    """Call ``writer(tmp_path)`` and move the result onto ``target`` atomically (``clean``: as
    :func:`atomic_path`)."""
    with atomic_path(target, clean=clean) as tmp:
        writer(tmp)
    return Path(target)


class OutputGroup:
    """The files of one run, which appear in ``folder`` all together or not at all.

    Use as a context manager: write each file at :meth:`path` (a path in the staging folder); on
    a clean exit the group is committed (:meth:`commit`), on an exception the stage is deleted and
    ``folder`` is left exactly as it was. A SIGKILL at any moment leaves either an uncommitted
    stage (deleted by the next run in ``folder``: the old files stay) or a committed one (rolled
    forward by the next run: the new files appear together), see :func:`clean_stale`.

    Args:
        folder: The output folder (created if missing).

    Raises:
        OutputError: the folder or the staging folder cannot be created (on entering).
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.stage: Path | None = None
        self.paths: list[Path] = []
        self._names: list[str] = []
        self._committed = False

    def __enter__(self) -> OutputGroup:
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            clean_stale(self.folder)
            self.stage = Path(tempfile.mkdtemp(prefix=f"{STAGE_PREFIX}{os.getpid()}.",
                                               dir=self.folder))
        except OSError as exc:
            raise OutputError(f"cannot create the output folder ({exc.strerror or exc})",
                              path=self.folder) from None
        _ACTIVE.add(str(self.stage.resolve()))
        return self

    def path(self, name: str) -> Path:
        """Where to write the group's file ``name`` (a plain file name, no folder).

        Raises:
            OutputError: ``name`` is not a plain file name, or is already in the group.
        """
        if self.stage is None:
            raise OutputError("the output group is not open", path=self.folder)
        if not _plain_name(name) or name == COMMIT_MARKER or name.startswith(STAGE_PREFIX):
            raise OutputError(f"not a plain output file name: {name!r}", path=self.folder)
        if name in self._names:
            raise OutputError(f"{name!r} is twice in one output group", path=self.folder)
        self._names.append(name)
        return self.stage / name

    def commit(self) -> list[Path]:
        """Move the staged files into place together; return their final paths.

        Raises:
            OutputError: a declared file was not written, or a target is a directory (checked
                before anything is moved).
        """
        if self.stage is None:
            raise OutputError("the output group is not open", path=self.folder)
        stage = self.stage
        for name in self._names:
            if not (stage / name).is_file():
                raise OutputError(f"{name} was not written", path=self.folder)
            target = self.folder / name
            if target.is_dir() or (target.exists() and not target.is_file()):
                raise OutputError("is a directory or not a regular file; nothing was written",
                                  path=target)
        for name in self._names:
            _fsync_file(stage / name)
        marker = stage / COMMIT_MARKER
        tmp = stage / f".{COMMIT_MARKER}.tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump({"pid": os.getpid(), "files": self._names}, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, marker)
        _fsync_dir(stage)
        # Committed: from here on, a kill or a failed move is finished by the next run.
        self._committed = True
        try:
            _roll_forward(stage, self.folder, self._names)
        except OSError as exc:
            raise OutputError(f"cannot move the outputs into place ({exc.strerror or exc}); the "
                              f"next run in this folder finishes the move from {stage.name}",
                              path=self.folder) from None
        self.paths = [self.folder / name for name in self._names]
        return self.paths

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        stage = self.stage
        try:
            if exc_type is None:
                self.commit()
        finally:
            if stage is not None:
                leftover = self._committed and any(
                    (stage / name).exists() for name in self._names)
                if not leftover:  # a committed stage with files left is for the next run
                    shutil.rmtree(stage, ignore_errors=True)
                _ACTIVE.discard(str(stage.resolve()))
            self.stage = None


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
