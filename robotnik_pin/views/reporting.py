"""Helpers for the report notebooks: write a case's files, and show its results as tables.

The notebooks in ``notebooks/`` show the API a user adapts (``load_robot``, ``case_motion``,
``simulate``, ``to_frame``, Pinocchio on ``traj.q``/``traj.v``/``traj.a``) and call these helpers
for the rest. They run in two ways:

- **in place**, opened from a clone in JupyterLab: their files go to ``out/notebooks/`` at the
  repository root (ignored by git), never beside the notebooks;
- **headless**, by the report build (:mod:`robotnik_pin.views.reports`), which sets two environment
  variables: ``ROBOTNIK_REPORT_DIR`` (where the files go: the build's staging folder) and
  ``ROBOTNIK_REPORT_QUICK`` (``1`` for short durations, as CI runs).

Figures are the PNG files written by :func:`robotnik_pin.views.outputs.write_trajectory_outputs`, the CLI's
own writer, displayed as images: one plotting code path. Times per configuration are those of
:func:`robotnik_pin.views.timing.time_simulation`, the one definition used everywhere.

Tables are rounded for reading (:func:`readable`): :data:`DECIMALS` = 6 decimals for lengths (m),
angles (rad) and their time derivatives, so that a value below 5e-7 in magnitude (such as a
round-off residue of 1e-66) shows as 0 and never as a lone exponent; counts as integers; residuals
in scientific notation with two digits; units in the headers. The CSV files keep full precision.
"""

from __future__ import annotations

import html
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pandas as pd
import pinocchio as pin

from robotnik_pin.core.points import COORDINATES, NUM_POINTS
from robotnik_pin.core.trajectory import Trajectory, simulate
from robotnik_pin.paper.cases import CaseSpec, case_motion
from robotnik_pin.robot.model import RobotModel, load_robot
from robotnik_pin.util.io import atomic_write_text
from robotnik_pin.views.outputs import write_trajectory_outputs
from robotnik_pin.views.timing import SimulationTiming, time_simulation

__all__ = [
    "DECIMALS",
    "FILE_LABELS",
    "TIMING_RUNS",
    "ZERO_BELOW",
    "CaseRun",
    "ReadableFrame",
    "ReportContext",
    "case_run",
    "context",
    "crosscheck",
    "default_output_dir",
    "equation_table",
    "inline_page",
    "jacobian_table",
    "parameters_table",
    "points_scene",
    "printed_system_findings",
    "readable",
    "rest_points",
    "run_case",
    "timing_note",
    "urdf_tree",
]

QUICK_DURATION = 2.0  # s, per paper case in quick mode
QUICK_DURATIONS = {"D": 8.0}  # s: case D reaches its first curves
DT = 0.01  # s, the report's time step
DECIMALS = 6  # decimals shown for m, rad and their time derivatives
ZERO_BELOW = 1e-12  # |value| below this is shown as 0
TIMING_RUNS = 3  # simulate() calls whose median is the report's µs per configuration
POINT_NAMES = {
    1: "chassis CM", 2: "rocker 2 CM (RR)", 3: "rocker 3 CM (FR)", 4: "rocker 4 CM (RL)",
    5: "rocker 5 CM (FL)", 6: "wheel 6 (RR)", 7: "wheel 7 (FR)", 8: "wheel 8 (RL)",
    9: "wheel 9 (FL)", 10: "A on tyre 6", 11: "H on tyre 7", 12: "J on tyre 8",
    13: "N on tyre 9", 14: "A on ground", 15: "H on ground", 16: "J on ground", 17: "N on ground",
}
SYMBOLS = {"x": "x", "y": "y", "z": "z", "phi": "φ", "theta": "θ", "psi": "ψ"}
UNITS = {"position": ("m", "rad"), "velocity": ("m/s", "rad/s"),
         "acceleration": ("m/s²", "rad/s²")}
#: Human labels of the files a case writes, by role.
FILE_LABELS = {"csv": "table (CSV)", "parquet": "table (Parquet)", "png": "the paper's graphs (PNG)",
               "path_png": "path seen from above (PNG)", "animation": "animation (HTML)",
               "summary": "summary (JSON)"}


def default_output_dir() -> Path:
    """Where notebooks run in place write their files.

    From a clone (the package sits beside ``pyproject.toml`` and ``.git``): ``out/notebooks/`` at
    the repository root, which git ignores. From an installed package: ``robotnik_pin-output/``
    in the current directory, or in the system's temporary directory when the current directory
    is inside the installed package.
    """
    package = Path(__file__).resolve().parents[1]
    root = package.parent
    if (root / "pyproject.toml").is_file() and (root / ".git").exists():
        return root / "out" / "notebooks"
    cwd = Path.cwd().resolve()
    if cwd == package or package in cwd.parents:
        return Path(tempfile.gettempdir()) / "robotnik_pin-output"
    return cwd / "robotnik_pin-output"


class ReadableFrame(pd.DataFrame):
    """A DataFrame displayed with a fixed number of decimals in every float column.

    Attributes:
        decimals: Decimals shown (the values are rounded to as many by :func:`readable`).
    """

    _metadata: ClassVar[list[str]] = ["decimals"]
    decimals: int = DECIMALS

    @property
    def _constructor(self):
        return ReadableFrame

    def _format_float(self, x: float) -> str:
        return f"{x:.{self.decimals}f}"

    def _repr_html_(self) -> str:
        return self.to_html(notebook=True, float_format=self._format_float,
                            max_rows=pd.get_option("display.max_rows"),
                            max_cols=pd.get_option("display.max_columns"))

    def __repr__(self) -> str:
        return self.to_string(float_format=self._format_float,
                              max_rows=pd.get_option("display.max_rows"),
                              max_cols=pd.get_option("display.max_columns"))


def readable(frame: pd.DataFrame, quantity: str | None = None, decimals: int = DECIMALS
             ) -> ReadableFrame:
    """A copy of ``frame`` rounded for reading, displayed with ``decimals`` decimals.

    Float columns are rounded to ``decimals`` decimals, with magnitudes below
    :data:`ZERO_BELOW` (and −0) shown as 0; other columns are left as they are. With
    ``quantity`` (``"position"``, ``"velocity"`` or ``"acceleration"``), columns named after the
    coordinates (``x`` … ``psi``) are renamed with their symbol and unit, e.g. ``x [m]``,
    ``φ [rad/s]``. An index named ``t`` becomes ``t [s]``.
    """
    out = ReadableFrame(frame.copy())
    out.decimals = int(decimals)
    for col in out.columns:
        values = out[col]
        if pd.api.types.is_float_dtype(values):
            arr = values.to_numpy(dtype=float)
            out[col] = np.where(np.abs(arr) < ZERO_BELOW, 0.0, np.round(arr, decimals)) + 0.0
    if out.index.name == "t":
        out.index = out.index.rename("t [s]")
    if quantity is not None:
        lin, ang = UNITS[quantity]

        def label(c: Any) -> Any:
            key = c if isinstance(c, str) else None
            if key in ("x", "y", "z"):
                return f"{SYMBOLS[key]} [{lin}]"
            if key in ("phi", "theta", "psi"):
                return f"{SYMBOLS[key]} [{ang}]"
            return c

        out = out.rename(columns=label)
        out.columns.name = None  # "coordinate": the headers say it
    return out


def timing_note(runs: int = TIMING_RUNS):
    """The definition of µs per configuration (:mod:`robotnik_pin.views.timing`), for display."""
    from IPython.display import Markdown

    from robotnik_pin.views.timing import DEFINITION

    return Markdown(f"*{DEFINITION.format(runs=runs)}*")


@dataclass(frozen=True)
class ReportContext:
    """Where a notebook writes and how long it runs.

    Attributes:
        out: Output directory (created).
        quick: Short durations for CI.
    """

    out: Path
    quick: bool

    def duration(self, full: float | None, case: str = "") -> float | None:
        """The duration to simulate (s): ``full``, or in quick mode the quick one of ``case``.

        ``full = None`` means the case's own default (case D: the whole path).
        """
        if not self.quick:
            return full
        short = QUICK_DURATIONS.get(case.upper(), QUICK_DURATION)
        return short if full is None else min(full, short)


def context() -> ReportContext:
    """The report context: ``ROBOTNIK_REPORT_DIR`` or :func:`default_output_dir`, and quick mode."""
    env = os.environ.get("ROBOTNIK_REPORT_DIR")
    out = Path(env).resolve() if env else default_output_dir()
    out.mkdir(parents=True, exist_ok=True)
    return ReportContext(out, os.environ.get("ROBOTNIK_REPORT_QUICK", "0") == "1")


def _sci(x: float) -> str:
    return f"{x:.1e}"


@dataclass
class CaseRun:
    """A solved case with its written files and its timing.

    Attributes:
        name: Stem of the files, e.g. ``case_A``.
        title: Human title.
        mode: Driving-mode code(s).
        trajectory: The solution.
        timing: Wall times of repeated solves (:func:`robotnik_pin.views.timing.time_simulation`).
        files: Written files by role (keys of :data:`FILE_LABELS`).
    """

    name: str
    title: str
    mode: str
    trajectory: Trajectory
    timing: SimulationTiming
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def us_per_configuration(self) -> float:
        """µs per configuration, as :mod:`robotnik_pin.views.timing` defines it."""
        return self.timing.us_per_configuration

    def summary(self) -> dict[str, Any]:
        """Final pose of rod 1, max residual, Newton iterations, time per configuration."""
        tr = self.trajectory
        pose = {c: float(tr.column(f"{c}_1")[-1]) for c in COORDINATES}
        s = tr.solver_summary()
        return {"name": self.name, "title": self.title, "mode": self.mode,
                "duration": float(tr.t[-1] - tr.t[0]), "configurations": int(tr.t.size),
                "final_pose": pose,
                "max_residual": s["max_residual"], "mean_iterations": s["mean_iterations"],
                "max_iterations": s["max_iterations"],
                "us_per_configuration": self.us_per_configuration,
                "timing_runs": self.timing.runs, "timing_seconds": list(self.timing.seconds),
                "files": {k: p.name for k, p in self.files.items()}}

    def files_table(self) -> pd.DataFrame:
        """The written files: what each is, and its path."""
        return pd.DataFrame(
            [{"file": FILE_LABELS.get(role, role), "path": str(p)} for role, p in self.files.items()]
        ).set_index("file")

    def figure(self, role: str = "png"):
        """The figure PNG the CLI's writer produced, for display in the notebook."""
        from IPython.display import Image

        return Image(filename=str(self.files[role]))

    def table(self, instants: list[float] | None = None, quantity: str = "position"
              ) -> pd.DataFrame:
        """The 17 significant points at chosen instants, rounded (:func:`readable`).

        Rows: (t [s], point); columns: name, then x, y, z [m…] and φ, θ, ψ [rad…] of ``quantity``.
        Default instants: first, middle and last.
        """
        tr = self.trajectory
        if instants is None:
            instants = [float(tr.t[0]), float(tr.t[tr.t.size // 2]), float(tr.t[-1])]
        rows = []
        for t in instants:
            k = int(np.argmin(np.abs(tr.t - t)))
            for i in range(1, NUM_POINTS + 1):
                rows.append({"t [s]": round(float(tr.t[k]), 6), "point": i,
                             "name": POINT_NAMES[i],
                             **dict(zip(COORDINATES, tr.point(i, quantity)[k], strict=True))})
        return readable(pd.DataFrame(rows).set_index(["t [s]", "point"]), quantity)

    def solver_stats(self) -> pd.DataFrame:
        """Newton iterations, residuals and µs per configuration, with units."""
        s = self.trajectory.solver_summary()
        fast, slow = self.timing.spread_us
        rows = [
            ("configurations", f"{s['configurations']:d}", ""),
            ("Newton iterations per configuration, mean", f"{s['mean_iterations']:.2f}", ""),
            ("Newton iterations per configuration, max", f"{s['max_iterations']:d}", ""),
            ("max ‖Φ‖∞ (position residual)", _sci(s["max_residual"]), "m, rad"),
            ("max ‖Φ_q v + Φ_t‖∞ (velocity residual)", _sci(s["max_velocity_residual"]),
             "m/s, rad/s"),
            ("max ‖Φ_q a − γ‖∞ (acceleration residual)", _sci(s["max_acceleration_residual"]),
             "m/s², rad/s²"),
            (f"µs per configuration (median of {self.timing.runs} runs)",
             f"{self.us_per_configuration:.0f}", f"µs (runs {fast:.0f}–{slow:.0f})"),
        ]
        return pd.DataFrame(rows, columns=["quantity", "value", "unit"]).set_index("quantity")

    def animation(self, width: int = 900, height: int = 520):
        """The exported meshcat animation, inline (see :func:`inline_page`)."""
        return inline_page(self.files["animation"], width, height)


def inline_page(page: Path, width: int = 900, height: int = 520):
    """A standalone HTML page (an exported animation) for display in a notebook.

    When the file sits in the current directory (the report build runs the kernel in the folder
    it writes), an iframe on the file, which the HTML page links; otherwise (a notebook run in
    place, whose files are elsewhere) the page itself, embedded with ``srcdoc``.
    """
    from IPython.display import HTML, IFrame

    if page.parent.resolve() == Path.cwd().resolve():
        return IFrame(page.name, width=width, height=height)
    return HTML(f'<div><iframe srcdoc="{html.escape(page.read_text(), quote=True)}" '
                f'width="{int(width)}" height="{int(height)}" style="border: none"></iframe></div>')


def _export_animation(robot: RobotModel, traj: Trajectory, path: Path) -> Path | None:
    try:
        from robotnik_pin.views.viz import export_html
    except ImportError:
        return None
    export_html(robot, traj, path)
    return path


def case_run(robot: RobotModel, case: CaseSpec, trajectory: Trajectory | None = None,
             ctx: ReportContext | None = None, *, dt: float = DT, runs: int = TIMING_RUNS
             ) -> CaseRun:
    """Write a solved case's CSV, figures, animation and summary into ``ctx.out``, and time it.

    Args:
        robot: The robot (loaded ``with_geometry=True`` for the animation).
        case: The case, from :func:`robotnik_pin.paper.cases.case_motion`.
        trajectory: Its solution (on any grid: the timing solves the same grid); solved here on
            ``case.times(dt)`` when ``None``.
        ctx: Report context; default :func:`context`.
        dt: Time step (s) of the grid.
        runs: ``simulate`` calls timed (:func:`robotnik_pin.views.timing.time_simulation`).
    """
    ctx = ctx or context()
    stem = f"case_{case.name}"
    times = trajectory.t if trajectory is not None else case.times(dt)
    timing = time_simulation(robot, case.motion, times, runs=runs, name=stem)
    traj = trajectory if trajectory is not None else timing.trajectory
    plan = None
    if case.scenario is not None:
        from robotnik_pin.motion.scenario import plan_view

        plan = plan_view(case.motion)
    written = write_trajectory_outputs(traj, ctx.out, stem, title=case.title,
                                       panel=case.name.lower(), path=plan)
    by_name = {Path(p).name: Path(p) for p in written}
    files = {role: by_name[n] for role, n in (("csv", f"{stem}.csv"), ("png", f"{stem}.png"),
                                              ("path_png", f"{stem}_path.png"),
                                              ("parquet", f"{stem}.parquet")) if n in by_name}
    anim = _export_animation(robot, traj, ctx.out / f"{stem}_animation.html")
    if anim is not None:
        files["animation"] = anim
    run = CaseRun(stem, case.title, case.mode, traj, timing, files)
    summary = ctx.out / f"{stem}.summary.json"
    run.files["summary"] = summary
    atomic_write_text(summary, json.dumps(run.summary(), indent=2))
    return run


def run_case(name: str, ctx: ReportContext | None = None, **options: Any) -> CaseRun:
    """Solve a paper case (A, B, C, D) and write its files: :func:`case_run` in one call.

    Args:
        name: Case letter.
        ctx: Report context; default from the environment.
        **options: Passed to :func:`robotnik_pin.paper.cases.case_motion` (velocity, radius).
    """
    ctx = ctx or context()
    robot = load_robot(with_geometry=True)
    case = case_motion(name, robot.params, duration=ctx.duration(None, str(name)), **options)
    return case_run(robot, case, None, ctx)


def parameters_table(robot: RobotModel) -> pd.DataFrame:
    """The robot's parameters with their units, as in ``robotnik_pin/data/robotnik.toml``."""
    units = {"radius": "m", "width": "m", "mass": "kg", "track": "m", "wheelbase": "m",
             "cm_height": "m", "length": "m", "height": "m", "rest_angle": "rad",
             "angle_limit": "rad", "spring_stiffness": "N·m/rad", "damping": "N·m·s/rad",
             "roll_gain": "rad/(m/s²)", "pitch_gain": "rad/(m/s²)", "response_time": "s"}
    rows = [{"section": sec, "key": key, "value": f"{val:g}" if isinstance(val, float) else val,
             "unit": units.get(key, "")}
            for sec, table in robot.params.to_dict().items() for key, val in table.items()]
    return pd.DataFrame(rows).set_index(["section", "key"])


def urdf_tree(robot: RobotModel) -> pd.DataFrame:
    """The kinematic tree as Pinocchio loaded it: joint, type, parent and child bodies, placement."""
    m = robot.model
    rows = []
    for jid in range(1, m.njoints):
        child = next(f.name for f in m.frames if f.parentJoint == jid
                     and f.type == pin.FrameType.BODY)
        parent_joint = m.parents[jid]
        parent = "world" if parent_joint == 0 else next(
            f.name for f in m.frames if f.parentJoint == parent_joint
            and f.type == pin.FrameType.BODY)
        xyz = m.jointPlacements[jid].translation
        rows.append({"joint": m.names[jid],
                     "type": m.joints[jid].shortname().removeprefix("JointModel"),
                     "parent": parent, "child": child, "nq": int(m.joints[jid].nq),
                     "x [m]": xyz[0], "y [m]": xyz[1], "z [m]": xyz[2]})
    return readable(pd.DataFrame(rows).set_index("joint"))


def rest_points(robot: RobotModel) -> pd.DataFrame:
    """The 17 significant points of the robot at rest on flat ground, rounded (:func:`readable`)."""
    from robotnik_pin.core.points import significant_points

    tab = significant_points(robot, robot.rest_configuration())
    rows = [{"point": i, "name": POINT_NAMES[i], **dict(zip(COORDINATES, tab[0, i - 1],
                                                            strict=True))}
            for i in range(1, NUM_POINTS + 1)]
    return readable(pd.DataFrame(rows).set_index("point"), "position")


def points_scene(robot: RobotModel, ctx: ReportContext | None = None,
                 name: str = "robot_points.html"):
    """The robot at rest in meshcat with its 17 significant points, written offline; inline."""
    from robotnik_pin.views.viz import export_html

    ctx = ctx or context()
    spec = case_motion("A", robot.params, duration=0.02)
    traj = simulate(robot, spec.motion, spec.times(0.01), name="robot at rest")
    page = export_html(robot, traj, ctx.out / name, markers=tuple(range(1, NUM_POINTS + 1)),
                       camera="follow", title="robot and its 17 significant points")
    return inline_page(page)


def equation_table(robot: RobotModel, mode: str = "a.1.2.2") -> tuple[pd.DataFrame, dict]:
    """The 40/24/16/16/4 breakdown of the paper's system for a mode, and the raw breakdown."""
    from robotnik_pin.paper.analysis import equation_breakdown
    from robotnik_pin.paper.cases import mode_example

    info = equation_breakdown(robot, mode_example(mode, robot.params), t=0.5)
    rows = [{"group": f"({g['key']}) {g['name']}", "equations": g["count"],
             "rows": f"Φ{g['rows'][0]}–Φ{g['rows'][1]}", "paper": g["printed"]}
            for g in info["groups"]]
    rows.append({"group": "total", "equations": info["equations"], "rows": "",
                 "paper": f"{info['variables']} variables, DOF {', '.join(info['dof']['names'])}"})
    return pd.DataFrame(rows).set_index("group"), info


def jacobian_table(info: dict) -> pd.DataFrame:
    """Rank and conditioning of the reduced and full Jacobians of :func:`equation_table`'s info."""
    rows = []
    for key, label in (("reduced", "reduced (DOF columns eliminated)"), ("full", "full")):
        r = info[key]
        rows.append({"Jacobian": label, "shape": f"{r['shape'][0]} × {r['shape'][1]}",
                     "rank": int(r["rank"]), "condition number": round(r["condition"], 2),
                     "largest σ": round(r["singular_value_max"], 6),
                     "smallest σ": round(r["singular_value_min"], 6),
                     "rank tolerance": _sci(r["rank_tolerance"])})
    return pd.DataFrame(rows).set_index("Jacobian")


def printed_system_findings(robot: RobotModel) -> pd.DataFrame:
    """Rank and conditioning of the system as printed versus the consistent one (case A)."""
    from robotnik_pin.paper.analysis import equation_breakdown, printed_variant_analysis

    motion = case_motion("A", robot.params).motion
    ours = equation_breakdown(robot, motion, t=0.5)
    printed = printed_variant_analysis(robot, motion)

    def cond(x: float) -> str:
        return "∞" if not np.isfinite(x) else f"{x:.3g}"

    rows = [{"system": "consistent (this package)", "rank (reduced 100×100)":
             int(ours["reduced"]["rank"]), "condition": cond(ours["reduced"]["condition"]),
             "smallest σ": _sci(ours["reduced"]["singular_value_min"]), "note": ""}]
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
            rows.append({"system": label, "rank (reduced 100×100)": int(r["rank"]),
                         "condition": cond(r["condition"]),
                         "smallest σ": _sci(r["singular_value_min"]), "note": note})
    return pd.DataFrame(rows).set_index("system")


def crosscheck(ctx: ReportContext | None = None, runs: int = TIMING_RUNS
               ) -> tuple[pd.DataFrame, Any]:
    """Both formulations on cases A–D: max difference of every CSV column, and µs per configuration.

    Args:
        ctx: Report context; default :func:`context`.
        runs: Calls of each formulation timed (:func:`robotnik_pin.views.timing.time_simulation`).

    Returns:
        A table (per case: configurations, max |Δ| over all 307 columns and all instants, max
        residual of the paper's system, µs per configuration of each formulation and their ratio)
        and the figure of max |Δ| over time, written to ``paper_crosscheck.png`` and returned as
        an image for display.
    """
    import matplotlib.pyplot as plt
    from IPython.display import Image

    from robotnik_pin.paper.formulation import simulate_paper
    from robotnik_pin.views.plots import save_figure

    ctx = ctx or context()
    robot = load_robot()
    rows, curves = [], {}
    for case in "ABCD":
        spec = case_motion(case, robot.params, duration=ctx.duration(None, case))
        times = spec.times(DT)
        ours = time_simulation(robot, spec.motion, times, runs=runs)
        paper = time_simulation(robot, spec.motion, times, runs=runs, simulator=simulate_paper)
        a = ours.trajectory.to_csv_frame().to_numpy()
        b = paper.trajectory.to_csv_frame().to_numpy()
        diff = np.abs(a - b)[:, 1:].max(axis=1)
        curves[case] = (times, diff)
        rows.append({"case": case, "configurations": int(times.size),
                     "max |Δ| (any column)": _sci(diff.max()),
                     "max ‖Φ‖∞ paper": _sci(paper.trajectory.residual.max()),
                     "µs per configuration, Pinocchio": round(ours.us_per_configuration),
                     "µs per configuration, paper": round(paper.us_per_configuration),
                     "paper / Pinocchio": round(paper.us_per_configuration
                                                / ours.us_per_configuration, 2)})
    fig, ax = plt.subplots(figsize=(9, 4), constrained_layout=True)
    for case, (t, d) in curves.items():
        ax.semilogy(t, np.maximum(d, 1e-17), label=f"case {case}")
    ax.axhline(1e-9, color="k", ls="--", lw=0.8, label="1e-9 (required)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("max |Δ| over the 307 CSV columns")
    ax.set_title("Paper formulation − Pinocchio formulation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    png = save_figure(fig, ctx.out / "paper_crosscheck.png")
    return pd.DataFrame(rows).set_index("case"), Image(filename=str(png))
