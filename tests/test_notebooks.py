"""The notebooks run: the quickstart in the default run, the branches and inverse-design
notebooks (with a budget of 4 iterations a problem) in the slow set."""

import os
import runpy

import numpy as np
import pytest

FOLDER = os.path.join(os.path.dirname(__file__), "..", "notebooks")
NOTEBOOK = os.path.join(FOLDER, "inverse_design.py")


def test_quickstart_notebook_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns = runpy.run_path(os.path.join(FOLDER, "quickstart.py"), run_name="__main__")
    assert bool(ns["sol"].success) and bool(ns["guess"].success)
    assert (tmp_path / "quickstart.png").stat().st_size > 10_000


@pytest.mark.slow
def test_branches_notebook_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("EPISHELL_QUICK", "1")
    monkeypatch.setenv("EPISHELL_OUT", str(tmp_path))
    ns = runpy.run_path(os.path.join(FOLDER, "branches.py"), run_name="__main__")
    assert ns["br"].stop_reason == "self_contact" and ns["br"].folds
    for name in ("branch_la035.png", "diagram_free.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name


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
