"""Every Scene field as a command-line flag, and the Scene of a command's flags over its
TOML file. Kept free of JAX imports, so that `epishell --help` stays fast."""

from __future__ import annotations

from typing import Annotated

import tomllib
import typer

#: the scene of `epishell steady` without flags
DEFAULT_SCENE = {"la": 0.3, "zeta_c": 4.0, "volume": "fixed"}


#: every Scene field as a flag (name -> help); kept here rather than read from `Scene` so
#: that `epishell --help` does not import JAX (tests/test_cli.py checks it against Scene)
SCENE_FIELDS = {
    "la": "active fraction la/L0 in (0, 1]",
    "zeta": "isotropic tension jump",
    "zeta_c": "isotropic bending jump",
    "zeta_n": "nematic tension jump",
    "zeta_cn": "nematic bending jump",
    "zeta0": "background isotropic tension",
    "zeta_c0": "background isotropic bending",
    "zeta_n0": "background nematic tension",
    "zeta_cn0": "background nematic bending",
    "width": "sigmoid width / L0",
    "K": "area modulus",
    "lc": "nematic length",
    "eta_b": "bulk viscosity (dynamics)",
    "eta_cb": "bending viscosity (dynamics)",
    "eta_V": "volume viscosity (dynamics)",
    "profile": "step | sigmoid | gaussian | sigmoids",
    "volume": "free | fixed",
    "coefficients": "comma-separated coefficients of a sigmoids profile",
    "nematic": "force (--nematic) or forbid (--no-nematic) the nematic field",
}
_TEXT_FIELDS = ("profile", "volume", "coefficients")


def scene_from(args: dict, scene_file: str | None, default: dict | None = None):
    """The Scene of a command's flags over its TOML file (ValueError naming what is wrong)."""
    import epishell_jax as es

    fields: dict = {}
    if scene_file is not None:
        try:
            with open(scene_file, "rb") as f:
                data = tomllib.load(f)
        except OSError as e:
            raise ValueError(f"--scene: cannot read {scene_file!r} ({e.strerror})") from e
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"--scene: {scene_file!r} is not valid TOML ({e})") from e
        data = data.get("scene", data)
        unknown = sorted(set(data) - set(SCENE_FIELDS))
        if unknown:
            raise ValueError(
                f"--scene: {scene_file!r} has unknown fields {unknown} (Scene fields: "
                f"{', '.join(SCENE_FIELDS)})"
            )
        fields.update(data)
    given = {k: v for k, v in args.items() if v is not None}
    if isinstance(given.get("coefficients"), str):
        try:
            given["coefficients"] = [float(v) for v in given["coefficients"].split(",")]
        except ValueError as e:
            raise ValueError(f"--coefficients must be comma-separated numbers: {e}") from e
    if not fields and not given:
        fields = dict(DEFAULT_SCENE if default is None else default)
    fields.update(given)
    return es.Scene(**fields)


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def scene_options(fn):
    """Give a command every Scene field as a flag (the same names everywhere: `--zeta-c`,
    `--K`, `--eta-V`, ...) and `--scene FILE.toml`; they arrive as `scene_args` (a dict,
    None where not given) and `scene_file`."""
    import functools
    import inspect
    import typing

    params = []
    for name, help in SCENE_FIELDS.items():
        if name == "nematic":
            ann = Annotated[bool | None, typer.Option("--nematic/--no-nematic", help=help)]
        else:
            typ = str if name in _TEXT_FIELDS else float
            ann = Annotated[typ | None, typer.Option(_flag(name), help=help)]
        params.append(
            inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=None, annotation=ann)
        )
    params.append(
        inspect.Parameter(
            "scene",
            inspect.Parameter.KEYWORD_ONLY,
            default=None,
            annotation=Annotated[str | None, typer.Option("--scene", help="TOML scene file")],
        )
    )
    hints = typing.get_type_hints(fn, include_extras=True)
    own = [
        p.replace(annotation=hints.get(k, p.annotation), kind=inspect.Parameter.KEYWORD_ONLY)
        for k, p in inspect.signature(fn).parameters.items()
        if k not in ("scene_args", "scene_file")
    ]

    @functools.wraps(fn)
    def wrapper(**kw):
        scene_args = {k: kw.pop(k) for k in SCENE_FIELDS}
        return fn(scene_args=scene_args, scene_file=kw.pop("scene"), **kw)

    wrapper.__signature__ = inspect.Signature(own + params)
    return wrapper


def title(sc) -> str:
    """A figure title: la, the nonzero activities and the volume mode."""
    parts = [f"la={float(sc.la):g}"]
    for f in ("zeta", "zeta_c", "zeta_n", "zeta_cn"):
        v = float(getattr(sc, f))
        if v:
            parts.append(f"{f}={v:g}")
    parts.append(f"{sc.volume} volume")
    return ", ".join(parts)
