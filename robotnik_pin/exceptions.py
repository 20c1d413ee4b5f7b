"""The project's exceptions: one root type, subclasses that carry their context.

Callers catch :class:`RobotnikError` and still get the details of what went wrong and where.
"""

from __future__ import annotations

from typing import Any


def _located(message: str, source: Any, where: str) -> str:
    """``source: where: message``, leaving out the parts that are missing."""
    parts = ([str(source)] if source is not None else []) + ([where] if where else [])
    return f"{': '.join(parts)}: {message}" if parts else message


class RobotnikError(Exception):
    """Root of every error raised on purpose by robotnik_pin."""


class ParameterError(RobotnikError):
    """A robot parameter file or value is malformed.

    Attributes:
        key: Dotted name of the offending key (e.g. ``"wheel.radius"``), or ``None``.
        source: File the value came from, if any.
    """

    def __init__(self, message: str, *, key: str | None = None, source: Any = None) -> None:
        where = []
        if source is not None:
            where.append(str(source))
        if key is not None:
            where.append(f"key '{key}'")
        prefix = ": ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)
        self.detail = message
        self.key = key
        self.source = source


class URDFError(RobotnikError):
    """A URDF file cannot be read, or does not describe the expected robot."""

    def __init__(self, message: str, *, path: Any = None) -> None:
        super().__init__(f"{path}: {message}" if path is not None else message)
        self.path = path


class OutputError(RobotnikError):
    """An output cannot be written: the folder is a file, not writable, or the name is unsafe.

    Raised before the solve wherever it can be checked, so that nothing is computed for nothing and
    nothing is half-written.

    Attributes:
        path: The offending path.
        option: The option or key that named it (e.g. ``"--out"``), if any.
    """

    def __init__(self, message: str, *, path: Any = None, option: str | None = None) -> None:
        where = [w for w in (option, None if path is None else str(path)) if w]
        super().__init__(f"{' '.join(where)}: {message}" if where else message)
        self.path = path
        self.option = option


class InputError(RobotnikError):
    """An input value is invalid (non-finite, out of range, wrong shape).

    Attributes:
        name: Name of the offending input.
    """

    def __init__(self, message: str, *, name: str | None = None) -> None:
        super().__init__(f"{name}: {message}" if name else message)
        self.name = name


class WheelInputError(InputError):
    """A wheel log (CSV of θ6, θ8 or ω6, ω8 over t) is unreadable or its data are invalid.

    The message names the file, the column and the line, e.g.
    ``drive.csv: line 7, column 't': t is not strictly increasing (...)``.

    Attributes:
        path: The file.
        column: The offending column (e.g. ``"omega_6"``), or ``None`` for the whole file.
        row: The line number of the file as an editor shows it (the header is on its own line,
            line 1 when no comment precedes it), or ``None`` for the whole file.
    """

    def __init__(self, message: str, *, path: Any = None, column: str | None = None,
                 row: int | None = None) -> None:
        where = ([f"line {row}"] if row is not None else []) + (
            [f"column '{column}'"] if column is not None else [])
        RobotnikError.__init__(self, _located(message, path, ", ".join(where)))
        self.name = column
        self.detail = message
        self.path = path
        self.column = column
        self.row = row


class ModeError(InputError):
    """Inputs contradict the driving mode (e.g. theta6 != theta8 in a straight mode).

    Attributes:
        mode: The paper's code of the mode, e.g. ``"a.1.2.2"``.
        time: Time (s) at which the contradiction was found, if known.
    """

    def __init__(
        self, message: str, *, mode: str | None = None, time: float | None = None
    ) -> None:
        parts = []
        if mode is not None:
            parts.append(f"mode {mode}")
        if time is not None:
            parts.append(f"t = {time:.6g} s")
        prefix = ", ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)
        self.mode = mode
        self.time = time


class SolverError(RobotnikError):
    """A solver failed. Carries the configuration and the offending constraint rows.

    Attributes:
        q: Configuration at which the solver stopped.
        rows: Names of the constraint rows with the largest residual or the singular ones.
        history: Residual norms of the Newton iterations, if any.
        time: Time (s) of the configuration, if known.
    """

    def __init__(
        self,
        message: str,
        *,
        q: Any = None,
        rows: list[str] | None = None,
        history: list[float] | None = None,
        time: float | None = None,
    ) -> None:
        detail = message
        if time is not None:
            detail = f"t = {time:.6g} s: {detail}"
        if rows:
            detail += f" (rows: {', '.join(rows)})"
        super().__init__(detail)
        self.q = q
        self.rows = rows or []
        self.history = history or []
        self.time = time


class ConvergenceError(SolverError):
    """Newton-Raphson did not reach the tolerance within the iteration limit, or diverged."""


class SingularJacobianError(SolverError):
    """The constraint Jacobian is singular (e.g. a rocker at its reach limit)."""


class GroundReachError(SolverError):
    """A wheel cannot reach the ground (its rocker would have to leave its range)."""


class PathError(InputError):
    """A path section or a chain of sections is invalid (bad length, discontinuous joint...).

    Attributes:
        section: Index (0-based) of the offending section, or ``None``.
        key: The offending key or quantity (e.g. ``"curvature"``), or ``None``.
    """

    def __init__(
        self, message: str, *, section: int | None = None, key: str | None = None
    ) -> None:
        parts = []
        if section is not None:
            parts.append(f"section {section}")
        if key is not None:
            parts.append(f"'{key}'")
        prefix = " ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)
        self.section = section
        self.key = key


class _KeyedInputError(InputError):
    """An input file's error located by its file and key: ``source: 'key': message``.

    Attributes:
        key: The offending key, or ``None``; source: the file, if any; detail: the message
            without its location.
    """

    def __init__(self, message: str, *, key: str | None = None, source: Any = None) -> None:
        RobotnikError.__init__(self, _located(message, source, f"'{key}'" if key else ""))
        self.name = key
        self.detail = message
        self.key = key
        self.source = source


class TerrainError(_KeyedInputError):
    """A terrain is invalid (a malformed heightmap, file or ``[terrain]`` table), or a point is
    outside it.

    Attributes:
        key: The offending key of a terrain table, e.g. ``"x_max"``, or ``None``.
        source: File the terrain came from, if any.
        detail: The message without its location.
    """


class ScenarioError(InputError):
    """A scenario (path sections + speed profile, from a TOML file or built in code) is invalid.

    Attributes:
        section: Index (0-based, in file order) of the offending ``[[section]]``, or ``None`` for a
            top-level key.
        key: The offending key, e.g. ``"acceleration"``, ``"start.heading"`` or
            ``"robot.wheel.radius"``, or ``None``.
        source: File the scenario came from, if any.
    """

    def __init__(
        self,
        message: str,
        *,
        section: int | None = None,
        key: str | None = None,
        source: Any = None,
    ) -> None:
        where = ([f"section {section}"] if section is not None else []) + (
            [f"'{key}'"] if key is not None else [])
        RobotnikError.__init__(self, _located(message, source, " ".join(where)))
        self.name = key
        self.detail = message
        self.section = section
        self.key = key
        self.source = source


class SweepError(_KeyedInputError):
    """A sweep file is invalid (an unknown key, an empty axis, an axis that makes every run
    invalid), or its results folder cannot hold the sweep.

    Attributes:
        key: The offending key of the sweep file, e.g. ``"axis.0.values"``, or ``None``.
        source: The sweep file, if any.
        detail: The message without its location.
    """
