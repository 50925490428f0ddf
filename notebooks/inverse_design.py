# %% [markdown]
# # Inverse design of active shells
# Exact derivatives of steady shapes (implicit function theorem through the Newton solve)
# drive `es.design`, a Levenberg-Marquardt loop that warm-starts every steady state from
# the previous iterate. Three problems:
#
# 1. the nematic bending moment zeta_cn (la = 1, free volume) that makes a tube of a given
#    length, against eq:cylinder_radius and eq:cylinder_length;
# 2. recovering (la, zeta_c) of a scene from its shape alone;
# 3. a free-form smooth zeta_c(s0) (8 coefficients) for an invaginated shape of given pole
#    distance and indentation depth.
#
# Run as a script or open with jupytext. `EPISHELL_DESIGN_STEPS` caps the iterations
# (the test run uses 4), `EPISHELL_FIGURES` is the folder for the figures.

# %%
import math
import os
import time

import matplotlib

matplotlib.use("Agg")
import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import epishell_jax as es  # noqa: E402

STEPS = int(os.environ.get("EPISHELL_DESIGN_STEPS", "30"))
FIGURES = os.environ.get(
    "EPISHELL_FIGURES", os.path.join(os.path.dirname(os.path.abspath(__file__)), "figures")
)
os.makedirs(FIGURES, exist_ok=True)
PROGRESS = STEPS > 4
timings = {}


def meridian(ax, sol, **kw):
    p = sol.sample(400)
    (line,) = ax.plot(p["x"], p["z"], **kw)
    ax.plot(-p["x"], p["z"], color=line.get_color(), ls=line.get_linestyle(), lw=kw.get("lw"))
    ax.set_aspect("equal")
    return p


def convergence(ax, res, title):
    h = res.history
    ax.semilogy(np.arange(len(h["loss"])), np.maximum(h["loss"], 1e-32), "o-", label="loss")
    ax.semilogy(
        np.arange(len(h["loss"])), np.maximum(h["grad_norm"], 1e-32), "s--", label="|gradient|"
    )
    ax.set_xlabel("iteration")
    ax.set_title(title)
    ax.legend()


# %% [markdown]
# ## 1. A tube of length 6 from the nematic bending moment
# For la = 1 and zeta_cn < 0 the shell becomes a cylinder of radius R_c = 2 kappa/|zeta_cn|
# (eq:cylinder_radius) with the area of the sphere, so its length is
# L_c = -zeta_cn R0^2 / kappa (eq:cylinder_length with la = L0). The paper's example
# length 3.0 needs zeta_cn ~ -1.9, a rounded shape, not a tube; we ask for 6.

# %%
t0 = time.perf_counter()
scene1 = es.Scene(la=1.0, zeta_cn=-4.0, volume="free")
start1 = es.solve_steady(scene1, rtol=1e-8, steps=128, max_steps_per_segment=128)
res1 = es.design(
    scene1,
    {"pole_distance": 6.0},
    ("zeta_cn",),
    steps=STEPS,
    rtol=1e-8,
    guess=start1,
    solve_options=dict(max_steps_per_segment=128),
    progress=PROGRESS,
)
timings["problem 1"] = time.perf_counter() - t0
zcn = float(res1.params[0])
x_mid = res1.state.sample(401)["x"][200]
print(
    f"zeta_cn = {zcn:.8f}: pole distance {float(res1.state.pole_distance):.10f} "
    f"(target 6), tube radius {x_mid:.6f} vs eq:cylinder_radius {-2 / zcn:.6f}, "
    f"eq:cylinder_length {-zcn * (1 - math.cos(math.pi)) / 2:.4f} (end caps: the rest)"
)

fig, axes = plt.subplots(1, 2, figsize=(9, 4))
meridian(axes[0], start1, color="0.6", ls="--", lw=1.5, label="start zeta_cn = -4")
meridian(axes[0], res1.state, color="C3", lw=2, label=f"designed zeta_cn = {zcn:.3f}")
axes[0].legend(loc="lower center", fontsize=8)
axes[0].set_title("tube of length 6")
convergence(axes[1], res1, "Levenberg-Marquardt, 1 parameter")
fig.tight_layout()
fig.savefig(os.path.join(FIGURES, "design_tube.png"), dpi=100)

# %% [markdown]
# ## 2. Recover (la, zeta_c) from a shape
# The target is the meridian of la = 0.37, zeta_c = 6.1 (fixed volume), compared at 64
# points of equal normalised arclength s/L; the search starts at (0.3, 4).

# %%
t0 = time.perf_counter()
known = es.Scene(la=0.37, zeta_c=6.1, volume="fixed")
target2 = es.solve_steady(known, rtol=1e-9, steps=128)
start2 = known.replace(la=0.3, zeta_c=4.0)
res2 = es.design(
    start2, target2, ("la", "zeta_c"), steps=STEPS, solve_options=dict(steps=128), progress=PROGRESS
)
timings["problem 2"] = time.perf_counter() - t0
print(
    f"recovered la = {res2.params[0]:.10f}, zeta_c = {res2.params[1]:.10f} "
    f"(errors {res2.params[0] - 0.37:.1e}, {res2.params[1] - 6.1:.1e})"
)

fig, axes = plt.subplots(1, 3, figsize=(12, 4))
meridian(axes[0], target2, color="k", lw=3, label="target (0.37, 6.1)")
meridian(
    axes[0],
    es.solve_steady(start2, rtol=1e-6),
    color="0.6",
    ls="--",
    lw=1.5,
    label="start (0.3, 4)",
)
meridian(axes[0], res2.state, color="C1", lw=1.5, label="recovered")
axes[0].legend(loc="upper center", fontsize=8)
axes[0].set_title("shape")
axes[1].plot(res2.history["params"][:, 0], res2.history["params"][:, 1], "o-")
axes[1].plot([0.37], [6.1], "k*", ms=12)
axes[1].set_xlabel("la / L0")
axes[1].set_ylabel("zeta_c")
axes[1].set_title("iterates")
convergence(axes[2], res2, "Levenberg-Marquardt, 2 parameters")
fig.tight_layout()
fig.savefig(os.path.join(FIGURES, "design_recover.png"), dpi=100)

# %% [markdown]
# ## 3. A smooth zeta_c(s0) for an invaginated shape
# zeta_c(s0) = 8 sum_k c_k f(s0, mu_k, L0/16), 8 sigmoids (profile="sigmoids"). Target:
# pole distance 1.5 and indentation depth 0.03 (the rim below the south pole), through a
# residual function of the state (`loss=`).

# %%
t0 = time.perf_counter()
c0 = np.array([1.0, 1.0, 0.6, 0.2, 0.0, 0.0, 0.0, 0.0])
scene3 = es.Scene(profile="sigmoids", coefficients=c0, zeta_c=8.0, volume="fixed")
start3 = es.solve_steady(scene3, rtol=1e-9, steps=128)


def residual3(st):
    return jnp.stack([st.pole_distance - 1.5, es.indentation_depth(st) - 0.03])


res3 = es.design(
    scene3, None, ("coefficients",), loss=residual3, steps=STEPS, guess=start3, progress=PROGRESS
)
timings["problem 3"] = time.perf_counter() - t0
h3 = res3.history
print(
    f"loss {h3['loss'][0]:.3e} -> {h3['loss'][-1]:.3e} (ratio "
    f"{h3['loss'][-1] / h3['loss'][0]:.1e}); pole distance "
    f"{float(res3.state.pole_distance):.8f}, depth "
    f"{float(es.indentation_depth(res3.state)):.8f}"
)

fig, axes = plt.subplots(1, 3, figsize=(12, 4))
meridian(axes[0], start3, color="0.6", ls="--", lw=1.5, label="start")
meridian(axes[0], res3.state, color="C2", lw=2, label="designed")
axes[0].legend(loc="upper center", fontsize=8)
axes[0].set_title("pole distance 1.5, depth 0.03")
s0 = jnp.linspace(0.0, np.pi, 200)
for sc, style, lab in ((scene3, "--", "start"), (res3.scene, "-", "designed")):
    zc = es.activity_profile(sc, s0)["zeta_c"]
    axes[1].plot(np.asarray(s0) / np.pi, zc, style, label=lab)
axes[1].set_xlabel("s0 / L0")
axes[1].set_ylabel("zeta_c(s0)")
axes[1].legend()
axes[1].set_title("active bending profile")
convergence(axes[2], res3, "Levenberg-Marquardt, 8 parameters")
fig.tight_layout()
fig.savefig(os.path.join(FIGURES, "design_profile.png"), dpi=100)

# %%
print({k: f"{v:.1f} s" for k, v in timings.items()})
