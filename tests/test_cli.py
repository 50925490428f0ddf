import json

import xarray as xr
from typer.testing import CliRunner

from epishell_jax.cli import app

runner = CliRunner()


def test_steady_cli_json_netcdf_png(tmp_path):
    out, png = tmp_path / "s.nc", tmp_path / "s.png"
    res = runner.invoke(app, ["steady", "--la", "0.3", "--zeta", "5", "--volume", "fixed",
                              "--json", "--out", str(out), "--plot", str(png)])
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
