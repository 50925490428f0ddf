"""Dynamics: explicit steps of the shape with adaptive time steps, `evolve`, `Trajectory`."""
