# %% [markdown]
# # epishell_jax quickstart
# Steady shapes of an active epithelial shell (Khoromskaia & Salbreux). Run as a script
# or open with jupytext.

# %%
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import epishell_jax as es  # noqa: E402
from epishell_jax import plot  # noqa: E402

# %% isotropic bending in a south-pole patch, conserved volume
scene = es.Scene(la=0.3, zeta_c=4.0, volume="fixed")
sol = es.solve_steady(scene)
print(sol.summary())

# %% a small continuation in zeta_c with warm starts, drawn side by side
fig, axes = plt.subplots(1, 3, figsize=(9, 3.2))
guess = None
for ax, zc in zip(axes, (2.0, 4.0, 6.0), strict=True):
    guess = es.solve_steady(scene.replace(zeta_c=zc), guess=guess)
    plot.meridian(guess, ax=ax, title=f"zeta_c = {zc:g}")
fig.tight_layout()
fig.savefig("quickstart.png", dpi=100)
