"""The inverse-design notebook runs (with a budget of 4 iterations a problem)."""

import os
import runpy

import numpy as np
import pytest

NOTEBOOK = os.path.join(os.path.dirname(__file__), "..", "notebooks", "inverse_design.py")


# slow: 139 s of the default run (mostly compiling three design problems), which went
# over 15 min (15:36 measured in session 7); tests/test_design.py covers the API
@pytest.mark.slow
def test_inverse_design_notebook_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("EPISHELL_DESIGN_STEPS", "4")
    monkeypatch.setenv("EPISHELL_FIGURES", str(tmp_path))
    ns = runpy.run_path(NOTEBOOK, run_name="__main__")
    for name in ("design_tube.png", "design_recover.png", "design_profile.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name
    # four iterations already lower every loss (Levenberg-Marquardt accepts only descent)
    for key in ("res1", "res2", "res3"):
        loss = ns[key].history["loss"]
        assert len(loss) <= 5 and loss[-1] < loss[0], (key, loss)
    assert np.all(np.isfinite(ns["res3"].params))
