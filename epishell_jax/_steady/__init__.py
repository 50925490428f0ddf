"""Steady states: the jitted shooting kernel, guesses, mesh defaults, `SteadyState` and
`solve_steady`."""
