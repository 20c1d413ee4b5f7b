"""The robot: parameters, geometry and numbering, the URDF, the Pinocchio model, the 17 significant points."""
