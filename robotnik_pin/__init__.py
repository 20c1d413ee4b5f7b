"""robotnik_pin: 3D kinematics of a four-wheeled, four-rocker skid-steer robot, on Pinocchio.

Quick start::

    import robotnik_pin as rp

    robot = rp.load_robot()
    case = rp.case_motion("C", robot.params)
    traj = rp.simulate(robot, case.motion, rp.time_grid(10.0, 0.01))
    traj.to_frame()          # the paper's table: 17 points × (x, y, z, φ, θ, ψ) and derivatives

    wrapper = rp.load_robot_wrapper()   # a pinocchio.RobotWrapper, as example_robot_data.load()
"""

from robotnik_pin.core.constraints import ConstraintSet, standard_constraints
from robotnik_pin.core.dynamics import ContactDynamics, ForceTable, forces
from robotnik_pin.core.spring_formulation import SpringFormulation
from robotnik_pin.core.statics import Equilibrium, LiftOffError, SpringClosure, static_sample
from robotnik_pin.core.trajectory import Trajectory, simulate, time_grid
from robotnik_pin.exceptions import (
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
    TerrainError,
    URDFError,
    WheelInputError,
)
from robotnik_pin.motion.modes import MODES, DrivingMode, PathMotion, PolynomialInputs, WheelInputs
from robotnik_pin.motion.paths import Arc, Clothoid, CompositePath, Line
from robotnik_pin.motion.profiles import SpeedProfile, SpeedSegment, drive
from robotnik_pin.motion.scenario import Scenario, load_scenario
from robotnik_pin.motion.wheel_driven import WheelDrivenMotion
from robotnik_pin.motion.wheel_inputs import (
    MAX_WHEEL_RATE,
    FunctionInputs,
    SplineInputs,
    load_wheel_log,
    write_wheel_log,
)
from robotnik_pin.paper.analysis import equation_breakdown
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.paper.formulation import PaperFormulation, simulate_paper
from robotnik_pin.robot.model import RobotModel, load_robot, load_robot_wrapper, robot_from_parameters
from robotnik_pin.robot.parameters import RobotParameters, default_parameters, load_parameters
from robotnik_pin.robot.urdf_build import build_urdf, shipped_urdf_path
from robotnik_pin.terrain.contact import SurfaceTerrain, as_terrain
from robotnik_pin.terrain.loading import load_terrain
from robotnik_pin.terrain.planes import FlatTerrain, PlaneTerrain, Terrain
from robotnik_pin.terrain.surfaces import CosineBump, Heightmap, Ramp, Step, Surface, Waves

__version__ = "0.1.0"

__all__ = [
    "MAX_WHEEL_RATE",
    "MODES",
    "Arc",
    "Clothoid",
    "CompositePath",
    "ConstraintSet",
    "ContactDynamics",
    "ConvergenceError",
    "CosineBump",
    "DrivingMode",
    "Equilibrium",
    "FlatTerrain",
    "ForceTable",
    "FunctionInputs",
    "GroundReachError",
    "Heightmap",
    "InputError",
    "LiftOffError",
    "Line",
    "ModeError",
    "PaperFormulation",
    "ParameterError",
    "PathError",
    "PathMotion",
    "PlaneTerrain",
    "PolynomialInputs",
    "Ramp",
    "RobotModel",
    "RobotParameters",
    "RobotnikError",
    "Scenario",
    "ScenarioError",
    "SingularJacobianError",
    "SolverError",
    "SpeedProfile",
    "SpeedSegment",
    "SplineInputs",
    "SpringClosure",
    "SpringFormulation",
    "Step",
    "Surface",
    "SurfaceTerrain",
    "Terrain",
    "TerrainError",
    "Trajectory",
    "URDFError",
    "Waves",
    "WheelDrivenMotion",
    "WheelInputError",
    "WheelInputs",
    "__version__",
    "as_terrain",
    "build_urdf",
    "case_motion",
    "default_parameters",
    "drive",
    "equation_breakdown",
    "forces",
    "load_parameters",
    "load_robot",
    "load_robot_wrapper",
    "load_scenario",
    "load_terrain",
    "load_wheel_log",
    "robot_from_parameters",
    "shipped_urdf_path",
    "simulate",
    "simulate_paper",
    "standard_constraints",
    "static_sample",
    "time_grid",
    "write_wheel_log",
]
