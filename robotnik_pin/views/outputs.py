"""Writing a solved run to disk: the CSV table, its Parquet copy and the paper's figures.

One code path for the CLI and the report notebooks, so that a figure in a report is the figure the
CLI writes.

- :func:`run_to_files` solves and writes at once, streaming: each chunk of configurations goes to
  the CSV (and Parquet) file as soon as it is computed, and into a decimated in-memory copy of at
  most :data:`~robotnik_pin.core.trajectory.DEFAULT_PLOT_POINTS` (10 000) configurations (plus the last) from
  which the figures are drawn. Peak memory is bounded whatever the length of the run.
- :func:`write_trajectory_outputs` writes a :class:`~robotnik_pin.core.trajectory.Trajectory` already
  in memory.

The files of one run appear together or not at all (:class:`~robotnik_pin.util.io.OutputGroup`: staged
in a hidden folder, committed, then moved into place; see docs/outputs.md).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np

from robotnik_pin.core.trajectory import (
    DEFAULT_CHUNK_SIZE,
    DEFAULT_PLOT_POINTS,
    Motion,
    RunningSummary,
    Trajectory,
    TrajectoryCollector,
    TrajectorySink,
    csv_columns,
)
from robotnik_pin.exceptions import RobotnikError
from robotnik_pin.motion.scenario import PlanView
from robotnik_pin.robot.model import RobotModel
from robotnik_pin.util.io import OutputGroup, atomic_path
from robotnik_pin.views.plots import case_figure, path_figure, save_figure

__all__ = [
    "CSV_FLOAT_FORMAT",
    "CsvSink",
    "ParquetSink",
    "RunResult",
    "StreamSolver",
    "require_pyarrow",
    "run_to_files",
    "write_csv",
    "write_parquet",
    "write_trajectory_outputs",
]

#: Every number of the CSV is written with 17 significant digits: it reads back to the same double.
CSV_FLOAT_FORMAT = "%.17g"


def require_pyarrow(option: str | None = None) -> None:
    """Refuse Parquet output when pyarrow is missing (checked before any solve).

    Args:
        option: The option that asked for Parquet (e.g. ``"--parquet"``), named in the error.

    Raises:
        RobotnikError: pyarrow is not installed (``pip install 'robotnik_pin[parquet]'``).
    """
    import importlib.util

    if importlib.util.find_spec("pyarrow") is None:
        prefix = f"{option}: " if option else ""
        raise RobotnikError(f"{prefix}Parquet output needs pyarrow: "
                            "pip install 'robotnik_pin[parquet]'")


def write_csv(traj: Trajectory, path: str | Path) -> Path:
    """Write the flat CSV table (``t``, ``c_i``, ``dc_i``, ``ddc_i``) with full precision."""
    frame = traj.to_csv_frame()
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False, float_format=CSV_FLOAT_FORMAT)
    return Path(path)


def write_parquet(traj: Trajectory, path: str | Path) -> Path:
    """Write the same table as the CSV (same columns, float64) as Apache Parquet.

    Raises:
        RobotnikError: pyarrow is not installed (``pip install 'robotnik_pin[parquet]'``).
    """
    require_pyarrow()
    frame = traj.to_csv_frame()
    with atomic_path(path) as tmp:
        frame.to_parquet(tmp, index=False, engine="pyarrow")
    return Path(path)


class CsvSink:
    """Sink appending each chunk's rows to a CSV file, as :func:`write_csv` writes the whole run.

    Same columns (:func:`~robotnik_pin.core.trajectory.csv_columns`), same float format, header once:
    the file is byte for byte the one :func:`write_csv` (pandas) writes for the same run. Rows are
    formatted with one ``%`` operation per row (about ten times faster than pandas, which formats
    value by value); a chunk holding a NaN goes through pandas, which writes NaN as an empty
    field. The file is written in place (inside a staging folder when used by
    :func:`run_to_files`).

    Args:
        path: The CSV file (created or truncated on ``open``).
    """

    #: Rows formatted per ``write`` call on the file (bounds the temporary strings).
    BLOCK_ROWS = 256

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fh: IO[str] | None = None
        self._row = ""

    def open(self, times: np.ndarray, name: str) -> None:
        """Create the file (the header goes with the first chunk, whose columns it names)."""
        self._fh = open(self.path, "w", newline="", encoding="utf-8")
        self._row = ""

    def _header(self, columns: list[str]) -> None:
        assert self._fh is not None
        self._fh.write(",".join(columns) + "\n")
        self._row = ",".join([CSV_FLOAT_FORMAT] * len(columns)) + "\n"

    def write(self, start: int, chunk: Trajectory) -> None:
        """Append the chunk's rows."""
        if self._fh is None:
            raise RobotnikError(f"{self.path}: CSV sink written before it was opened")
        if not self._row:
            self._header(chunk.csv_columns())
        data = chunk.csv_array()
        if np.isnan(data).any():
            chunk.to_csv_frame().to_csv(self._fh, index=False, header=False,
                                        float_format=CSV_FLOAT_FORMAT)
            return
        row = self._row
        for b in range(0, data.shape[0], self.BLOCK_ROWS):
            self._fh.write("".join([row % tuple(r) for r in data[b:b + self.BLOCK_ROWS].tolist()]))

    def close(self) -> None:
        """Close the file (a run of no chunk still gets the table's header)."""
        if self._fh is not None:
            if not self._row:
                self._header(csv_columns())
            self._fh.close()
            self._fh = None


class ParquetSink:
    """Sink writing each chunk as a row group of an Apache Parquet file (``ParquetWriter``).

    Same columns and values (float64) as the CSV.

    Args:
        path: The Parquet file.

    Raises:
        RobotnikError: pyarrow is not installed.
    """

    def __init__(self, path: str | Path) -> None:
        require_pyarrow()
        self.path = Path(path)
        self._writer: Any = None

    def open(self, times: np.ndarray, name: str) -> None:
        """Nothing yet: the file is created with the first chunk's schema."""
        self._writer = None

    def write(self, start: int, chunk: Trajectory) -> None:
        """Append the chunk as a row group."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(chunk.to_csv_frame(), preserve_index=False)
        if self._writer is None:
            self._writer = pq.ParquetWriter(self.path, table.schema)
        self._writer.write_table(table)

    def close(self) -> None:
        """Write the footer and close the file."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None


class StreamSolver(Protocol):
    """A streaming solver: :func:`~robotnik_pin.core.trajectory.simulate_to` or
    :func:`~robotnik_pin.paper.formulation.simulate_paper_to`."""

    def __call__(self, robot: RobotModel, motion: Motion, times: np.ndarray,
                 sinks: Sequence[TrajectorySink], *, name: str = ...,
                 progress: Callable[[int, int], None] | None = ...,
                 chunk_size: int = ...) -> None:
        """Solve at every time of ``times`` and hand the chunks to ``sinks``."""


@dataclass
class RunResult:
    """What :func:`run_to_files` wrote and measured.

    Attributes:
        paths: The files written (CSV, PNG, path PNG, Parquet, extra files, in that order).
        summary: The solver summary of the whole run (as
            :meth:`~robotnik_pin.core.trajectory.Trajectory.solver_summary`).
        trajectory: The decimated copy the figures were drawn from (every configuration when the
            run has at most ``plot_points + 1``).
        seconds: Wall time of the solve and the streamed writes (s), figures excluded.
    """

    paths: list[Path]
    summary: dict[str, float]
    trajectory: Trajectory = field(repr=False)
    seconds: float = 0.0


def run_to_files(
    solver: StreamSolver,
    robot: RobotModel,
    motion: Motion,
    times: np.ndarray,
    out: str | Path,
    stem: str,
    *,
    title: str | None = None,
    panel: str = "",
    path: PlanView | np.ndarray | None = None,
    path_png: bool | None = None,
    parquet: bool = False,
    csv: bool = True,
    progress: Callable[[int, int], None] | None = None,
    name: str | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    plot_points: int = DEFAULT_PLOT_POINTS,
    extra: Mapping[str, str | bytes] | None = None,
    more_sinks: Callable[[Callable[[str], Path]], Sequence[TrajectorySink]] | None = None,
) -> RunResult:
    """Solve a run and write ``out/<stem>.csv``, ``.png`` (and ``_path.png``, ``.parquet``).

    The table is streamed to the files chunk by chunk as it is computed; the figures are drawn from
    a decimated copy. All files are staged and appear together when everything succeeded, or not
    at all (:class:`~robotnik_pin.util.io.OutputGroup`).

    Args:
        solver: :func:`~robotnik_pin.core.trajectory.simulate_to` or
            :func:`~robotnik_pin.paper.formulation.simulate_paper_to`.
        robot: The robot model.
        motion: The driving-mode closure.
        times: The time grid (s).
        out: Output folder (created if missing).
        stem: File name stem.
        title: Figure title (default: the run's name).
        panel: Letter of the panel labels of the six graphs.
        path: The requested path, a :class:`~robotnik_pin.motion.scenario.PlanView` (the figure then
            labels each section with its kind) or an (M, 2) array: also draw ``<stem>_path.png``.
        path_png: Draw ``<stem>_path.png`` (the track seen from above); default: when ``path`` is
            given (``True`` draws it without a requested path, e.g. a wheel-driven run).
        parquet: Also write ``<stem>.parquet`` (needs pyarrow; checked before the solve).
        csv: Write ``<stem>.csv`` (``False``: figures only, for benchmarks).
        progress: ``progress(k, N)`` after each configuration.
        name: Label of the run (default ``stem``).
        chunk_size: Configurations per chunk (the files do not depend on it).
        plot_points: Configurations of the decimated copy the figures are drawn from.
        extra: More files of the group, ``{file name: content}`` (e.g. a JSON summary).
        more_sinks: ``more_sinks(stage)`` gives further sinks of the run, whose files are
            ``stage(file name)`` in the group (e.g. the odometry errors of a log with ground
            truth); after the solve each one's ``finish()``, where it has one, stages its last
            files (its figures).

    Returns:
        The files, the solver summary and the decimated trajectory.

    Raises:
        OutputError: the folder cannot be written; RobotnikError: pyarrow missing; InputError,
        ModeError, SolverError subclasses: from the solver (nothing is written then).
    """
    if parquet:
        require_pyarrow()
    summary = RunningSummary()
    decimated = TrajectoryCollector(plot_points, history=False)
    with OutputGroup(out) as group:
        sinks: list[TrajectorySink] = [summary, decimated]
        if csv:
            sinks.append(CsvSink(group.path(f"{stem}.csv")))
        png = group.path(f"{stem}.png")
        draw_path = path is not None if path_png is None else path_png
        path_file = group.path(f"{stem}_path.png") if draw_path else None
        if parquet:
            sinks.append(ParquetSink(group.path(f"{stem}.parquet")))
        added = list(more_sinks(group.path)) if more_sinks is not None else []
        t0 = time.perf_counter()
        solver(robot, motion, times, [*sinks, *added], name=name or stem, progress=progress,
               chunk_size=chunk_size)
        seconds = time.perf_counter() - t0
        for sink in added:
            finish = getattr(sink, "finish", None)
            if finish is not None:
                finish()
        traj = decimated.trajectory()
        save_figure(case_figure(traj, title, panel), png)
        if path_file is not None:
            save_figure(path_figure(traj, path, title), path_file)
        _write_extra(group, extra)
    return RunResult(_in_order(group.paths, stem), summary.summary(), traj, seconds)


def _write_extra(group: OutputGroup, extra: Mapping[str, str | bytes] | None) -> None:
    """Stage the extra files ``{file name: content}`` of a run (bytes, or text as UTF-8)."""
    for fname, content in (extra or {}).items():
        target = group.path(fname)
        if isinstance(content, bytes):
            target.write_bytes(content)
        else:
            target.write_text(content, encoding="utf-8")


def _in_order(paths: list[Path], stem: str) -> list[Path]:
    """CSV, PNG, path PNG, Parquet, then the rest (the order callers index)."""
    rank = {f"{stem}.csv": 0, f"{stem}.png": 1, f"{stem}_path.png": 2, f"{stem}.parquet": 3}
    return sorted(paths, key=lambda p: rank.get(p.name, 4))


def write_trajectory_outputs(
    traj: Trajectory,
    out: str | Path,
    stem: str,
    *,
    title: str | None = None,
    panel: str = "",
    path: PlanView | np.ndarray | None = None,
    parquet: bool = False,
    extra: Mapping[str, str | bytes] | None = None,
) -> list[Path]:
    """Write ``out/<stem>.csv`` and ``out/<stem>.png`` (the paper's six graphs) of a trajectory.

    When ``path`` is given (a path of several sections), also ``out/<stem>_path.png``: the path
    seen from above, coloured by section. With ``parquet``, also ``out/<stem>.parquet`` (the CSV's
    table); ``extra`` adds files ``{name: content}``. The files appear together or not at all.

    Returns:
        The written paths: CSV, PNG, path PNG, Parquet, extra files.
    """
    if parquet:
        require_pyarrow()
    figures = [(f"{stem}.png", case_figure(traj, title, panel))]
    if path is not None:
        figures.append((f"{stem}_path.png", path_figure(traj, path, title)))
    with OutputGroup(out) as group:
        sink = CsvSink(group.path(f"{stem}.csv"))
        sink.open(traj.t, traj.name)
        try:
            sink.write(0, traj)
        finally:
            sink.close()
        for fname, fig in figures:
            save_figure(fig, group.path(fname))
        if parquet:
            traj.to_csv_frame().to_parquet(group.path(f"{stem}.parquet"), index=False,
                                           engine="pyarrow")
        _write_extra(group, extra)
    return _in_order(group.paths, stem)
