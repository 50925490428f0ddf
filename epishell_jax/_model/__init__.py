"""The model: scene parameters, layout of the unknowns, active profiles, shape and nematic
equations, pole limits and observables of a shape."""
