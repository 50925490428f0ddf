import json

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from epishell_jax.cli import app

runner = CliRunner()


def test_steady_cli_json_netcdf_png(tmp_path):
    out, png = tmp_path / "s.nc", tmp_path / "s.png"
    res = runner.invoke(
        app,
        [
            "steady",
            "--la",
            "0.3",
            "--zeta",
            "5",
            "--volume",
            "fixed",
            "--json",
            "--out",
            str(out),
            "--plot",
            str(png),
        ],
    )
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    assert summary["success"] and abs(summary["L"] - 3.141592653589793) < 1e-7
    ds = xr.open_dataset(out)
    assert ds["x"].shape == (400,) and float(ds.attrs["L"]) == summary["L"]
    assert png.stat().st_size > 1000


def test_steady_cli_scene_file_and_bad_input(tmp_path):
    f = tmp_path / "scene.toml"
    f.write_text('[scene]\nla = 0.5\nzeta = 10.0\nvolume = "free"\n')
    res = runner.invoke(app, ["steady", "--scene", str(f), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output.strip().splitlines()[-1])["L1"] is not None
    res = runner.invoke(app, ["steady", "--la", "1.5"])
    assert res.exit_code == 2 and "la" in res.output
    # a missing or malformed scene file is a usage error naming --scene, not a traceback
    res = runner.invoke(app, ["steady", "--scene", str(tmp_path / "missing.toml")])
    assert res.exit_code == 2 and "--scene" in res.output and "missing.toml" in res.output
    bad = tmp_path / "bad.toml"
    bad.write_text("[scene\nla = 0.5\n")
    for cmd in (["steady"], ["evolve"], ["branch", "--to", "1"]):
        res = runner.invoke(app, [*cmd, "--scene", str(bad)])
        assert res.exit_code == 2 and "not valid TOML" in res.output, (cmd, res.output)
    # evolve takes the nematic and background flags of steady
    res = runner.invoke(
        app,
        [
            "evolve",
            "--la",
            "0.3",
            "--zeta-n0",
            "1",
            "--zeta-cn0",
            "1",
            "--lc",
            "0.7",
            "--t-end",
            "0.01",
        ],
    )
    assert res.exit_code == 2 and "lc" in res.output


def test_branch_cli(tmp_path):
    out, png = tmp_path / "b.nc", tmp_path / "b.png"
    res = runner.invoke(
        app,
        [
            "branch",
            "--la",
            "0.35",
            "--volume",
            "free",
            "--to",
            "3",
            "--max-steps",
            "4",
            "--json",
            "--out",
            str(out),
            "--plot",
            str(png),
        ],
    )
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    assert summary["stop_reason"] in ("max_steps", "reached")
    assert summary["rows"] == 5 or summary["control_end"] == 3.0
    ds = xr.open_dataset(out)
    assert ds.sizes["step"] == summary["rows"]
    assert png.stat().st_size > 1000


def test_diagram_cli_resume(tmp_path):
    out, png, ck = tmp_path / "d.nc", tmp_path / "d.png", tmp_path / "ck.pkl"
    args = [
        "diagram",
        "--la-values",
        "0.3,0.35",
        "--volume",
        "free",
        "--to",
        "3",
        "--max-steps",
        "3",
        "--json",
        "--out",
        str(out),
        "--plot",
        str(png),
        "--checkpoint",
        str(ck),
    ]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    first = xr.open_dataset(out)["L"].values
    res = runner.invoke(app, args)  # resumes the finished checkpoint: same result
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    assert summary["la"] == [0.3, 0.35]
    np.testing.assert_array_equal(xr.open_dataset(out)["L"].values, first)
    assert png.stat().st_size > 1000
    res = runner.invoke(app, ["diagram", "--la-values", "0.3,0.2"])
    assert res.exit_code == 2 and "increasing" in res.output


def test_every_command_takes_every_scene_field_as_the_same_flag():
    import dataclasses
    import inspect

    import epishell_jax as es
    from epishell_jax._cli.scene_flags import SCENE_FIELDS
    from epishell_jax.cli import branch, diagram, evolve, stability, steady

    fields = {f.name for f in dataclasses.fields(es.Scene)} - {"batched"}
    assert set(SCENE_FIELDS) == fields
    for cmd in (steady, branch, diagram, evolve, stability):
        assert fields | {"scene"} <= set(inspect.signature(cmd).parameters), cmd.__name__
    res = runner.invoke(app, ["evolve", "--help"])
    for name in ("eta_V", "coefficients", "zeta_cn0"):
        assert "--" + name.replace("_", "-") in res.output


def test_unknown_scene_file_field_is_a_one_line_usage_error(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("la = 0.3\nzeta_cc = 1.0\n")
    for cmd in (["steady"], ["evolve"], ["diagram"]):
        res = runner.invoke(app, [*cmd, "--scene", str(f)])
        assert res.exit_code == 2 and "unknown fields ['zeta_cc']" in res.output, res.output
        assert "Traceback" not in res.output


def test_help_and_bad_flags_answer_without_importing_jax():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from epishell_jax.cli import app\n"
        "try:\n"
        "    app(['steady', '--bogus'])\n"
        "except SystemExit as e:\n"
        "    assert e.code == 2, e.code\n"
        "try:\n"
        "    app(['--help'])\n"
        "except SystemExit as e:\n"
        "    assert e.code == 0, e.code\n"
        "assert 'jax' not in sys.modules, 'jax was imported'\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


# ~60 s of compilation beside the stability tests; the default run keeps the usage error
@pytest.mark.slow
def test_stability_cli_json_netcdf_png(tmp_path):
    """`epishell stability`: the homogeneous sphere's spectrum (stable, rates negative)."""
    import epishell_jax as es

    nc, png = tmp_path / "spec.nc", tmp_path / "modes.png"
    res = runner.invoke(
        app,
        ["stability", "--la", "1", "--zeta", "10", "--volume", "free", "--n", "16"]
        + ["--nodes", "65", "--json", "--out", str(nc), "--plot", str(png)],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.output.strip().splitlines()[-1])
    assert out["stable"] is True and out["n_unstable"] == 0
    assert all(r < 0 for r in out["leading"])
    assert es.load(nc).n_unstable == 0 and png.stat().st_size > 1000


def test_stability_cli_usage_error():
    res = runner.invoke(app, ["stability", "--la", "1", "--zeta", "1", "--n", "1"])
    assert res.exit_code == 2 and "n must be" in res.output


def test_branch_and_diagram_commands_default_to_the_library_step_budget():
    """`epishell branch` and `epishell diagram` take `continue_branch` and
    `phase_diagram`'s default budget (ContinuationOptions().max_steps), so a diagram
    does not stop short of a range a branch reaches."""
    import inspect

    from epishell_jax import cli
    from epishell_jax._continuation.options import ContinuationOptions

    budget = ContinuationOptions().max_steps
    for command in (cli.branch, cli.diagram):
        assert inspect.signature(command).parameters["max_steps"].default == budget
