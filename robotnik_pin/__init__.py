"""robotnik_pin: 3D kinematics of a four-wheeled, four-rocker skid-steer robot, on Pinocchio.

Quick start::

    import robotnik_pin as rp

    robot = rp.load_robot()
    case = rp.case_motion("C", robot.params)
    traj = rp.simulate(robot, case.motion, rp.time_grid(10.0, 0.01))
    traj.to_frame()          # the paper's table: 17 points × (x, y, z, φ, θ, ψ) and derivatives

    wrapper = rp.load_robot_wrapper()   # a pinocchio.RobotWrapper, as example_robot_data.load()
"""

from .cases import case_motion
from .constraints import ConstraintSet, standard_constraints
from .exceptions import (
    ConvergenceError,
    GroundReachError,
    InputError,
    ModeError,
    ParameterError,
    PathError,
    RobotnikError,
    ScenarioError,
    SingularJacobianError,
    SolverError,
    URDFError,
)
from .model import RobotModel, load_robot, load_robot_wrapper, robot_from_parameters
from .modes import MODES, DrivingMode, PathMotion, PolynomialInputs, WheelInputs
from .motion import SpeedProfile, SpeedSegment, drive
from .paper_analysis import equation_breakdown
from .paper_formulation import PaperFormulation, simulate_paper
from .parameters import RobotParameters, default_parameters, load_parameters
from .paths import Arc, Clothoid, CompositePath, Line
from .scenario import Scenario, load_scenario
from .terrain import FlatTerrain, PlaneTerrain, Terrain
from .trajectory import Trajectory, simulate, time_grid
from .urdf_build import build_urdf, shipped_urdf_path

__version__ = "0.1.0"

__all__ = [
    "MODES",
    "Arc",
    "Clothoid",
    "CompositePath",
    "ConstraintSet",
    "ConvergenceError",
    "DrivingMode",
    "FlatTerrain",
    "GroundReachError",
    "InputError",
    "Line",
    "ModeError",
    "PaperFormulation",
    "ParameterError",
    "PathError",
    "PathMotion",
    "PlaneTerrain",
    "PolynomialInputs",
    "RobotModel",
    "RobotParameters",
    "RobotnikError",
    "Scenario",
    "ScenarioError",
    "SingularJacobianError",
    "SolverError",
    "SpeedProfile",
    "SpeedSegment",
    "Terrain",
    "Trajectory",
    "URDFError",
    "WheelInputs",
    "__version__",
    "build_urdf",
    "case_motion",
    "default_parameters",
    "drive",
    "equation_breakdown",
    "load_parameters",
    "load_robot",
    "load_robot_wrapper",
    "load_scenario",
    "robot_from_parameters",
    "shipped_urdf_path",
    "simulate",
    "simulate_paper",
    "standard_constraints",
    "time_grid",
]
