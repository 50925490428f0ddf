"""The paper's figure panels: one `Panel` each, named after the figure's label (after
its colon, lower case) and the panel letter, e.g. `bending-c` for Fig. Bending (c).

A computed panel has a `compute(quick, work) -> (Dataset, groups)` (its data and NetCDF
groups, e.g. a `Diagram`'s lanes; `work` is a folder for checkpoints of long
computations) and a `draw(ds, groups, path)` that makes its PNG from that data alone.
Panels that share a computation name the same `data` key (e.g. Fig. convergence a and
b), which `reproduce` computes once per run. Drawings of the model (sketches) are listed
with `computed=False`; panels not implemented yet are listed with `compute=None`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Panel:
    """One panel of the paper: `name` (e.g. "bending-c"), `figure` (the paper's label),
    `title` (what it shows), `data` (the key of its computation; panels with the same
    key share it), `compute(quick, work) -> (Dataset, groups)` and
    `draw(ds, groups, path)`; `computed` is
    False for drawings of the model, which are not computed."""

    name: str
    figure: str
    title: str
    data: str | None = None
    compute: Callable | None = None
    draw: Callable | None = None
    computed: bool = True

    @property
    def status(self) -> str:
        """'drawing' (a sketch of the model), 'ready' or 'not implemented'."""
        if not self.computed:
            return "drawing"
        return "ready" if self.compute is not None else "not implemented"


def _letters(prefix: str, figure: str, letters: str, titles: dict) -> list[Panel]:
    return [Panel(f"{prefix}-{c}", figure, titles.get(c, f"Fig. {figure} ({c})")) for c in letters]


def _all_panels() -> dict[str, Panel]:
    """Every panel the issue names, with the implemented ones filled in."""
    from . import (
        appendix,
        bending,
        bending_necks,
        disc,
        dynamics,
        nematic_bending,
        order,
        overview,
        signed_diagrams,
    )

    modules = (
        bending,
        bending_necks,
        dynamics,
        order,
        signed_diagrams,
        nematic_bending,
        appendix,
        disc,
        overview,
    )
    implemented = {p.name: p for m in modules for p in m.PANELS}
    names = [
        *_letters("bending", "Bending", "abcdefghi", {}),
        *_letters("orderparameter", "orderparameter", "ab", {}),
        *_letters("nematic", "Nematic", "abcdefghi", {}),
        *_letters("nematicbending", "NematicBending", "abcdefg", {}),
        Panel("figoverview", "figoverview", "summary of shape changes"),
        *_letters("convergence", "convergence", "ab", {}),
        *_letters("rescalingtension", "rescalingtension", "ab", {}),
        Panel("supplementaryfigarea", "supplementaryfigarea", "maximal relative area change"),
        *_letters("supplefig_bending", "supplefig_Bending", "ab", {}),
        *_letters("supplefig_nematic", "supplefig_Nematic", "abc", {}),
        *_letters("supplefig_nematictorque", "supplefig_NematicTorque", "ab", {}),
        *_letters("supplementaryfigdisk", "supplementaryfigdisk", "abc", {}),
    ]
    sketches = [
        Panel("geometry", "geometry", "sketch of the surface geometry", computed=False),
        Panel("integralnfb", "IntegralNFB", "sketch of the force-balance surface", computed=False),
        Panel("plate", "plate", "sketch of the bilayered disc", computed=False),
    ]
    out = {p.name: implemented.get(p.name, p) for p in names}
    missing = set(implemented) - set(out)
    if missing:  # a panel module names a panel the paper does not have
        raise RuntimeError(f"unknown panels {sorted(missing)}")
    out.update({p.name: p for p in sketches})
    return out


_PANELS: dict[str, Panel] | None = None


def panels() -> dict[str, Panel]:
    """name -> Panel, in the paper's order (built on first use)."""
    global _PANELS
    if _PANELS is None:
        _PANELS = _all_panels()
    return _PANELS
