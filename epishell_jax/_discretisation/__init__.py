"""Discretisation of the arclength: the shooting mesh, the shooting problem (RK4 +
Richardson), dense sampling, the segment rule and the node remesher."""
