"""Figures in the paper's style: meridian sections (active region red, passive blue,
director lines where the nematic field is nonzero), branch plots in the (control, V) and
(control, P) planes, shape diagrams with small shapes at their (la, control) positions and
the event lines, snapshot strips and movies of a trajectory.

    import epishell_jax as es
    from epishell_jax import plot
    ax = plot.meridian(es.solve_steady(es.Scene()))
    plot.save(ax, "shape.png")

matplotlib is imported inside the functions, so that `import epishell_jax` and the CLI
do not pay for it.
"""

from __future__ import annotations

from ._plot.diagrams import branches, diagram, diagram_lines, fold_lines
from ._plot.shapes import meridian, modes, save_meridian
from ._plot.style import ACTIVE, LABELS, PASSIVE, save
from ._plot.trajectories import movie, snapshots

__all__ = [
    "meridian",
    "save_meridian",
    "branches",
    "diagram",
    "diagram_lines",
    "fold_lines",
    "snapshots",
    "movie",
    "modes",
    "save",
    "ACTIVE",
    "PASSIVE",
    "LABELS",
]
