"""The core: kinematics of one configuration, constraint rows, solvers, trajectories."""
