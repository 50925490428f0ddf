# %% [markdown]
# # Solution branches and shape diagrams
#
# Isotropic active bending (Fig. Bending of the paper): follow the branch of steady
# shapes from the sphere as the bending-moment jump `zeta_c` of the active cap grows,
# through the fold, to the event that ends it; then a small shape diagram over la.
# (jupytext percent format: `jupytext --to ipynb notebooks/branches.py`.)

# %%
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import epishell_jax as es  # noqa: E402
from epishell_jax import plot  # noqa: E402

QUICK = os.environ.get("EPISHELL_QUICK", "0") == "1"
OUT = os.environ.get("EPISHELL_OUT", ".")

# %% [markdown]
# ## One branch: la = 0.35, free volume
# The branch passes a fold (zeta_c turns back) and ends when the two poles touch.

# %%
br = es.continue_branch(es.Scene(la=0.35, volume="free"), "zeta_c", 15.0, progress=True)
print(br.stop_reason, br.events)
fig, axes = plt.subplots(1, 2, figsize=(9, 4))
plot.branches([br], "volume", ax=axes[0])
plot.branches([br], "pole_distance", ax=axes[1])
fig.tight_layout()
fig.savefig(os.path.join(OUT, "branch_la035.png"), dpi=110)

# %% [markdown]
# ## A shape diagram, all lanes batched
# Free volume: the neck-constriction line follows the analytic ideal-neck curve (green).

# %%
la = np.array([0.1, 0.85, 0.9]) if QUICK else np.round(np.linspace(0.05, 0.95, 10), 3)
d = es.phase_diagram(es.Scene(volume="free"), "zeta_c", la, 35.0, progress=True)
print(d.to_xarray()[["fold_line", "neck_line", "self_contact_line"]])
ax = plot.diagram(d)
ax.figure.savefig(os.path.join(OUT, "diagram_free.png"), dpi=110)
