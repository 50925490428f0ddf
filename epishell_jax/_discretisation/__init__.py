"""Discretisation of the arclength: the shooting mesh, the shooting problem (RK4 +
Richardson), dense sampling, the segment rule and the node remesher.

There are two node movers, on purpose: `remesh` places the shooting nodes of a steady
solve (numpy, on the host, between solves) and `_dynamics/nodes` the material nodes of a
dynamics run (JAX, inside the compiled time step, where a host round trip a step would
cost more than the step)."""
