"""Writing a solved trajectory to disk: the CSV table and the paper's figures.

One code path for the CLI and the report notebooks, so that a figure in a report is the figure the
CLI writes. Every file is written atomically (temporary file, then ``os.replace``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .exceptions import RobotnikError
from .io import atomic_path
from .plots import case_figure, path_figure, save_figure
from .trajectory import Trajectory

__all__ = ["write_csv", "write_parquet", "write_trajectory_outputs"]


def write_csv(traj: Trajectory, path: str | Path) -> Path:
    """Write the flat CSV table (``t``, ``c_i``, ``dc_i``, ``ddc_i``) with full precision."""
    frame = traj.to_csv_frame()
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.17g")
    return Path(path)


def write_parquet(traj: Trajectory, path: str | Path) -> Path:
    """Write the same table as the CSV (same columns, float64) as Apache Parquet.

    Raises:
        RobotnikError: pyarrow is not installed (``pip install 'robotnik_pin[parquet]'``).
    """
    try:
        import pyarrow  # noqa: F401
    except ImportError as exc:
        raise RobotnikError("Parquet output needs pyarrow: pip install 'robotnik_pin[parquet]'"
                            ) from exc
    frame = traj.to_csv_frame()
    with atomic_path(path) as tmp:
        frame.to_parquet(tmp, index=False, engine="pyarrow")
    return Path(path)


def write_trajectory_outputs(
    traj: Trajectory,
    out: str | Path,
    stem: str,
    *,
    title: str | None = None,
    panel: str = "",
    path_xy: np.ndarray | None = None,
    parquet: bool = False,
) -> list[Path]:
    """Write ``out/<stem>.csv`` and ``out/<stem>.png`` (the paper's six graphs).

    When ``path_xy`` is given (a path of several sections), also ``out/<stem>_path.png``: the path
    seen from above, coloured by section. With ``parquet``, also ``out/<stem>.parquet`` (the CSV's
    table). Figures are drawn before anything is written, so a plotting error leaves no file
    behind.

    Returns:
        The written paths.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figures = [(out / f"{stem}.png", case_figure(traj, title, panel))]
    if path_xy is not None:
        figures.append((out / f"{stem}_path.png", path_figure(traj, path_xy, title)))
    written = [write_csv(traj, out / f"{stem}.csv")]
    for png, fig in figures:
        written.append(save_figure(fig, png))
    if parquet:
        written.append(write_parquet(traj, out / f"{stem}.parquet"))
    return written
