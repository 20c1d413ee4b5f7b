"""Motion inputs: paths, driving modes, speed profiles and path-driven wheel inputs, scenarios."""
