"""Helpers for the report notebooks: run a case, write its files, and show its results.

The notebooks in ``notebooks/`` stay thin: each calls these functions. The report build
(:mod:`robotnik_pin.reports`) runs them headless with two environment variables:

- ``ROBOTNIK_REPORT_DIR``: where the notebooks write their CSV, PNG, animation and summary files
  (default: the current directory);
- ``ROBOTNIK_REPORT_QUICK``: ``1`` for short durations (CI).

Figures are the PNG files written by :func:`robotnik_pin.outputs.write_trajectory_outputs`, the CLI's
own writer, displayed as images: one plotting code path.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pinocchio as pin

from .cases import case_motion
from .io import atomic_write_text
from .model import RobotModel, load_robot
from .outputs import write_trajectory_outputs
from .points import COORDINATES, NUM_POINTS
from .trajectory import Trajectory, simulate

__all__ = [
    "CaseRun",
    "ReportContext",
    "context",
    "crosscheck",
    "equation_table",
    "parameters_table",
    "points_scene",
    "printed_system_findings",
    "rest_points",
    "run_case",
    "urdf_tree",
]

QUICK_DURATION = 2.0  # s, per paper case in quick mode
QUICK_DURATIONS = {"D": 8.0}  # s: case D reaches its first curves
POINT_NAMES = {
    1: "chassis CM", 2: "rocker 2 CM (RR)", 3: "rocker 3 CM (FR)", 4: "rocker 4 CM (RL)",
    5: "rocker 5 CM (FL)", 6: "wheel 6 (RR)", 7: "wheel 7 (FR)", 8: "wheel 8 (RL)",
    9: "wheel 9 (FL)", 10: "A on tyre 6", 11: "H on tyre 7", 12: "J on tyre 8",
    13: "N on tyre 9", 14: "A on ground", 15: "H on ground", 16: "J on ground", 17: "N on ground",
}


@dataclass(frozen=True)
class ReportContext:
    """Where a notebook writes and how long it runs.

    Attributes:
        out: Output directory (created).
        quick: Short durations for CI.
    """

    out: Path
    quick: bool

    def duration(self, full: float, case: str = "") -> float:
        """The duration to simulate (s): ``full``, or the quick one of ``case``."""
        return min(full, QUICK_DURATIONS.get(case, QUICK_DURATION)) if self.quick else full


def context() -> ReportContext:
    """The report context from the environment (see module docstring)."""
    out = Path(os.environ.get("ROBOTNIK_REPORT_DIR", ".")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    return ReportContext(out, os.environ.get("ROBOTNIK_REPORT_QUICK", "0") == "1")


@dataclass
class CaseRun:
    """A solved case with its written files.

    Attributes:
        name: Stem of the files, e.g. ``case_A``.
        title: Human title.
        mode: Driving-mode code(s).
        trajectory: The solution.
        seconds: Wall time of the solve (s).
        files: Written files by role (``csv``, ``png``, ``path_png``, ``animation``, ``summary``).
    """

    name: str
    title: str
    mode: str
    trajectory: Trajectory
    seconds: float
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def us_per_configuration(self) -> float:
        """Solve time per configuration (µs)."""
        return self.seconds / self.trajectory.t.size * 1e6

    def summary(self) -> dict[str, Any]:
        """Final pose of rod 1, max residual, Newton iterations, time per configuration."""
        tr = self.trajectory
        pose = {c: float(tr.column(f"{c}_1")[-1]) for c in COORDINATES}
        s = tr.solver_summary()
        return {"name": self.name, "title": self.title, "mode": self.mode,
                "duration": float(tr.t[-1] - tr.t[0]), "final_pose": pose,
                "max_residual": s["max_residual"], "mean_iterations": s["mean_iterations"],
                "max_iterations": s["max_iterations"],
                "us_per_configuration": self.us_per_configuration,
                "files": {k: p.name for k, p in self.files.items()}}

    def figure(self, role: str = "png"):
        """The figure PNG the CLI's writer produced, for display in the notebook."""
        from IPython.display import Image

        return Image(filename=str(self.files[role]))

    def table(self, instants: list[float] | None = None, quantity: str = "position"
              ) -> pd.DataFrame:
        """The 17 significant points at chosen instants (rows: t, point; columns: x … ψ)."""
        tr = self.trajectory
        if instants is None:
            instants = [float(tr.t[0]), float(tr.t[tr.t.size // 2]), float(tr.t[-1])]
        rows = []
        for t in instants:
            k = int(np.argmin(np.abs(tr.t - t)))
            for i in range(1, NUM_POINTS + 1):
                rows.append({"t (s)": float(tr.t[k]), "point": i, "name": POINT_NAMES[i],
                             **dict(zip(COORDINATES, tr.point(i, quantity)[k], strict=True))})
        return pd.DataFrame(rows).set_index(["t (s)", "point"])

    def solver_stats(self) -> pd.DataFrame:
        """Newton iterations, residuals and time per configuration."""
        tr = self.trajectory
        s = tr.solver_summary()
        return pd.DataFrame(
            {"value": [s["configurations"], s["mean_iterations"], s["max_iterations"],
                       s["max_residual"], s["max_velocity_residual"],
                       s["max_acceleration_residual"], self.us_per_configuration]},
            index=["configurations", "mean Newton iterations", "max Newton iterations",
                   "max ‖Φ‖∞", "max ‖Φ_q v + Φ_t‖∞", "max ‖Φ_q a − γ‖∞",
                   "µs per configuration"])

    def animation(self, width: int = 900, height: int = 520):
        """The exported meshcat animation, inline (an iframe on the standalone HTML file)."""
        from IPython.display import IFrame

        return IFrame(self.files["animation"].name, width=width, height=height)


def _export_animation(robot: RobotModel, traj: Trajectory, path: Path) -> Path | None:
    try:
        from .viz import export_html
    except ImportError:
        return None
    export_html(robot, traj, path)
    return path


def run_case(name: str, ctx: ReportContext | None = None, **options: Any) -> CaseRun:
    """Solve a paper case (A, B, C, D) and write its CSV, figures, animation and summary.

    Args:
        name: Case letter.
        ctx: Report context; default from the environment.
        **options: Passed to :func:`robotnik_pin.cases.case_motion` (velocity, radius).
    """
    ctx = ctx or context()
    robot = load_robot(with_geometry=True)
    spec = case_motion(name, robot.params, **options)
    if ctx.quick:
        spec = case_motion(name, robot.params, duration=ctx.duration(spec.duration, spec.name),
                           **options)
    times = spec.times(0.01)
    stem = f"case_{spec.name}"
    t0 = time.perf_counter()
    traj = simulate(robot, spec.motion, times, name=stem)
    seconds = time.perf_counter() - t0
    path_xy = None
    if spec.scenario is not None:
        from .scenario import plan_view

        path_xy = plan_view(spec.motion).xy
    written = write_trajectory_outputs(traj, ctx.out, stem, title=spec.title,
                                       panel=spec.name.lower(), path_xy=path_xy)
    files = {"csv": written[0], "png": written[1]}
    if len(written) > 2:
        files["path_png"] = written[2]
    anim = _export_animation(robot, traj, ctx.out / f"{stem}_animation.html")
    if anim is not None:
        files["animation"] = anim
    run = CaseRun(stem, spec.title, spec.mode, traj, seconds, files)
    summary = ctx.out / f"{stem}.summary.json"
    run.files["summary"] = summary
    atomic_write_text(summary, json.dumps(run.summary(), indent=2))
    return run


def parameters_table(robot: RobotModel) -> pd.DataFrame:
    """The robot's parameters with their units, as in ``robotnik_pin/data/robotnik.toml``."""
    units = {"radius": "m", "width": "m", "mass": "kg", "track": "m", "wheelbase": "m",
             "cm_height": "m", "length": "m", "height": "m", "rest_angle": "rad",
             "angle_limit": "rad", "spring_stiffness": "N·m/rad", "damping": "N·m·s/rad",
             "roll_gain": "rad/(m/s²)", "pitch_gain": "rad/(m/s²)", "response_time": "s"}
    rows = [{"section": sec, "key": key, "value": val, "unit": units.get(key, "")}
            for sec, table in robot.params.to_dict().items() for key, val in table.items()]
    return pd.DataFrame(rows).set_index(["section", "key"])


def urdf_tree(robot: RobotModel) -> pd.DataFrame:
    """The kinematic tree as Pinocchio loaded it: joint, type, parent body, child body, axis."""
    m = robot.model
    rows = []
    for jid in range(1, m.njoints):
        child = next(f.name for f in m.frames if f.parentJoint == jid
                     and f.type == pin.FrameType.BODY)
        parent_joint = m.parents[jid]
        parent = "world" if parent_joint == 0 else next(
            f.name for f in m.frames if f.parentJoint == parent_joint
            and f.type == pin.FrameType.BODY)
        rows.append({"joint": m.names[jid], "type": m.joints[jid].shortname(),
                     "parent": parent, "child": child, "nq": m.joints[jid].nq,
                     "placement xyz (m)": np.round(m.jointPlacements[jid].translation, 4)})
    return pd.DataFrame(rows).set_index("joint")


def rest_points(robot: RobotModel) -> pd.DataFrame:
    """The 17 significant points of the robot at rest on flat ground."""
    from .points import significant_points

    tab = significant_points(robot, robot.rest_configuration())
    rows = [{"point": i, "name": POINT_NAMES[i], **dict(zip(COORDINATES, tab[0, i - 1],
                                                            strict=True))}
            for i in range(1, NUM_POINTS + 1)]
    return pd.DataFrame(rows).set_index("point")


def points_scene(robot: RobotModel, ctx: ReportContext | None = None,
                 name: str = "robot_points.html"):
    """The robot at rest in meshcat with its 17 significant points, written offline; an iframe."""
    from IPython.display import IFrame

    from .cases import case_motion
    from .viz import export_html

    ctx = ctx or context()
    spec = case_motion("A", robot.params, duration=0.02)
    traj = simulate(robot, spec.motion, spec.times(0.01), name="robot at rest")
    export_html(robot, traj, ctx.out / name, markers=tuple(range(1, NUM_POINTS + 1)),
                camera="follow", title="robot and its 17 significant points")
    return IFrame(name, width=900, height=520)


def equation_table(robot: RobotModel, mode: str = "a.1.2.2") -> tuple[pd.DataFrame, dict]:
    """The 40/24/16/16/4 breakdown of the paper's system for a mode, and the raw breakdown."""
    from .cases import mode_example
    from .paper_formulation import equation_breakdown

    info = equation_breakdown(robot, mode_example(mode, robot.params), t=0.5)
    rows = [{"group": f"({g['key']}) {g['name']}", "equations": g["count"],
             "rows": f"Φ{g['rows'][0]}–Φ{g['rows'][1]}", "paper": g["printed"]}
            for g in info["groups"]]
    rows.append({"group": "total", "equations": info["equations"], "rows": "",
                 "paper": f"{info['variables']} variables, DOF {', '.join(info['dof']['names'])}"})
    return pd.DataFrame(rows).set_index("group"), info


def printed_system_findings(robot: RobotModel) -> pd.DataFrame:
    """Rank and conditioning of the system as printed versus the consistent one (case A)."""
    from .cases import case_motion
    from .paper_formulation import equation_breakdown, printed_variant_analysis

    motion = case_motion("A", robot.params).motion
    ours = equation_breakdown(robot, motion, t=0.5)
    printed = printed_variant_analysis(robot, motion)
    rows = [{"system": "consistent (this package)", "rank (reduced 100×100)":
             ours["reduced"]["rank"], "condition": ours["reduced"]["condition"],
             "smallest σ": ours["reduced"]["singular_value_min"], "note": ""}]
    labels = {"rolling_chassis": "printed rolling x_w = R·θ_w, eqs. 9–12, no lateral row",
              "printed_axes": "printed Φ4/Φ5 (axis rows)"}
    for key, label in labels.items():
        if key in printed:
            r = printed[key]["reduced"]
            note = ""
            if key == "rolling_chassis":
                rc = printed[key]
                note = (f"null vector ∥ y₁ translation (|cos| = {rc['null_y_overlap']:.6f}); "
                        f"least squares: ‖Φ‖∞ = {rc['lsq_equal']['max']:.1e} with θ6 = θ8, "
                        f"{rc['lsq_unequal']['max']:.1e} with θ8 = θ6 + 0.1")
            rows.append({"system": label, "rank (reduced 100×100)": r["rank"],
                         "condition": r["condition"], "smallest σ": r["singular_value_min"],
                         "note": note})
    return pd.DataFrame(rows).set_index("system")


def crosscheck(ctx: ReportContext | None = None) -> tuple[pd.DataFrame, Any]:
    """Both formulations on cases A–D: max difference of every CSV column, and time per config.

    Returns:
        A table (per case: max |Δ| over all 307 columns and all instants, µs per configuration
        of each formulation and their ratio) and the figure of max |Δ| over time, written to
        ``paper_crosscheck.png`` and returned as an image for display.
    """
    import matplotlib.pyplot as plt
    from IPython.display import Image

    from .paper_formulation import simulate_paper
    from .plots import save_figure

    ctx = ctx or context()
    robot = load_robot()
    rows, curves = [], {}
    for case in "ABCD":
        spec = case_motion(case, robot.params)
        if ctx.quick:
            spec = case_motion(case, robot.params, duration=ctx.duration(spec.duration, case))
        times = spec.times(0.01)
        t0 = time.perf_counter()
        ours = simulate(robot, spec.motion, times)
        t1 = time.perf_counter()
        paper = simulate_paper(robot, spec.motion, times)
        t2 = time.perf_counter()
        a = ours.to_csv_frame().to_numpy()
        b = paper.to_csv_frame().to_numpy()
        diff = np.abs(a - b)[:, 1:].max(axis=1)
        curves[case] = (times, diff)
        n = times.size
        rows.append({"case": case, "configurations": n, "max |Δ| (any column)": diff.max(),
                     "max ‖Φ‖∞ paper": paper.residual.max(),
                     "µs/config Pinocchio": (t1 - t0) / n * 1e6,
                     "µs/config paper": (t2 - t1) / n * 1e6,
                     "paper / Pinocchio": (t2 - t1) / (t1 - t0)})
    fig, ax = plt.subplots(figsize=(9, 4), constrained_layout=True)
    for case, (t, d) in curves.items():
        ax.semilogy(t, np.maximum(d, 1e-17), label=f"case {case}")
    ax.axhline(1e-9, color="k", ls="--", lw=0.8, label="1e-9 (required)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("max |Δ| over the 307 CSV columns")
    ax.set_title("Paper formulation − Pinocchio formulation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    png = save_figure(fig, ctx.out / "paper_crosscheck.png")
    return pd.DataFrame(rows).set_index("case"), Image(filename=str(png))
