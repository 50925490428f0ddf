"""epishell_jax: mechanics of active epithelial shells in JAX (Khoromskaia & Salbreux)."""

from ._config import configure as configure

configure()

from ._collocation.nematic import NematicField as NematicField  # noqa: E402
from ._collocation.nematic import solve_nematic as solve_nematic  # noqa: E402
from ._continuation.branch import Branch as Branch  # noqa: E402
from ._continuation.branch import Event as Event  # noqa: E402
from ._continuation.continue_branch import continue_branch as continue_branch  # noqa: E402
from ._continuation.diagram import Diagram as Diagram  # noqa: E402
from ._continuation.diagram import phase_diagram as phase_diagram  # noqa: E402
from ._design.design import DesignResult as DesignResult  # noqa: E402
from ._design.design import LevenbergMarquardt as LevenbergMarquardt  # noqa: E402
from ._design.design import design as design  # noqa: E402
from ._design.design import indentation_depth as indentation_depth  # noqa: E402
from ._design.design import meridian_at as meridian_at  # noqa: E402
from ._discretisation.mesh import MultipleShooting as MultipleShooting  # noqa: E402
from ._dynamics.evolve import Trajectory as Trajectory  # noqa: E402
from ._dynamics.evolve import evolve as evolve  # noqa: E402
from ._model.scene import Scene as Scene  # noqa: E402
from ._model.scene import stack_scenes as stack_scenes  # noqa: E402
from ._results import RESULTS as RESULTS  # noqa: E402
from ._results import SolverError as SolverError  # noqa: E402
from ._steady.solve import solve_steady as solve_steady  # noqa: E402
from ._steady.state import SteadyState as SteadyState  # noqa: E402

__version__ = "0.1.0"
