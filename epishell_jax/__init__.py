"""epishell_jax: mechanics of active epithelial shells in JAX (Khoromskaia & Salbreux).

The public names below are imported on first use (PEP 562), so that the command line
(`epishell --help`, a bad flag) answers without importing JAX; `_config.configure()`
runs first and sets what JAX reads when it is imported.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from ._config import configure as configure

configure()

__version__ = "0.1.0"

#: public name -> the module that defines it
_PUBLIC = {
    "Scene": "._model.scene",
    "stack_scenes": "._model.scene",
    "activity_profile": "._model.equations",
    "RESULTS": "._results",
    "SolverError": "._results",
    "STOP_REASONS": "._results",
    "SteadyState": "._steady.state",
    "solve_steady": "._steady.solve",
    "NematicField": "._collocation.nematic",
    "solve_nematic": "._collocation.nematic",
    "Branch": "._continuation.branch",
    "Event": "._continuation.branch",
    "continue_branch": "._continuation.continue_branch",
    "switch_branch": "._continuation.switch",
    "fold_line": "._continuation.fold_line",
    "FoldLine": "._continuation.fold_line_result",
    "ContinuationOptions": "._continuation.options",
    "Diagram": "._continuation.diagram",
    "phase_diagram": "._continuation.diagram",
    "Trajectory": "._dynamics.trajectory",
    "evolve": "._dynamics.evolve",
    "delta_shape": "._dynamics.evolve",
    "EvolveOptions": "._dynamics.options",
    "DesignResult": "._design.result",
    "LevenbergMarquardt": "._design.design",
    "design": "._design.design",
    "indentation_depth": "._design.targets",
    "meridian_at": "._design.targets",
    "load": "._load",
    "Spectrum": "._stability.spectrum",
    "stability": "._stability.spectrum",
    "reproduce": "._reproduce.run",
    "panels": "._reproduce.registry",
}

__all__ = ["configure", "plot", "analytic", *_PUBLIC]


def __getattr__(name: str):
    if name in ("plot", "analytic"):
        return importlib.import_module("." + name, __name__)
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'epishell_jax' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # for type checkers and IDEs: the same names, imported eagerly
    from . import analytic as analytic
    from . import plot as plot
    from ._collocation.nematic import NematicField as NematicField
    from ._collocation.nematic import solve_nematic as solve_nematic
    from ._continuation.branch import Branch as Branch
    from ._continuation.branch import Event as Event
    from ._continuation.continue_branch import continue_branch as continue_branch
    from ._continuation.diagram import Diagram as Diagram
    from ._continuation.diagram import phase_diagram as phase_diagram
    from ._continuation.fold_line import fold_line as fold_line
    from ._continuation.fold_line_result import FoldLine as FoldLine
    from ._continuation.options import ContinuationOptions as ContinuationOptions
    from ._continuation.switch import switch_branch as switch_branch
    from ._design.design import LevenbergMarquardt as LevenbergMarquardt
    from ._design.design import design as design
    from ._design.result import DesignResult as DesignResult
    from ._design.targets import indentation_depth as indentation_depth
    from ._design.targets import meridian_at as meridian_at
    from ._dynamics.evolve import delta_shape as delta_shape
    from ._dynamics.evolve import evolve as evolve
    from ._dynamics.options import EvolveOptions as EvolveOptions
    from ._dynamics.trajectory import Trajectory as Trajectory
    from ._load import load as load
    from ._model.equations import activity_profile as activity_profile
    from ._model.scene import Scene as Scene
    from ._model.scene import stack_scenes as stack_scenes
    from ._reproduce.registry import panels as panels
    from ._reproduce.run import reproduce as reproduce
    from ._results import RESULTS as RESULTS
    from ._results import STOP_REASONS as STOP_REASONS
    from ._results import SolverError as SolverError
    from ._stability.spectrum import Spectrum as Spectrum
    from ._stability.spectrum import stability as stability
    from ._steady.solve import solve_steady as solve_steady
    from ._steady.state import SteadyState as SteadyState
