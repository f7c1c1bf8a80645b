"""Presets → tasks: how a batch bake splits each preset below the preset.

A preset becomes a :class:`PresetPlan`: its bundle path, its digest and a
list of :class:`Block` records, each one task of plain inputs
(:mod:`.tasks`). Where a preset splits:

* **heightfield presets** — the visibility textures S_i in blocks of
  :data:`VISIBILITY_BLOCK` directions (each direction is traced on its own,
  with the re-entry cap of the whole set:
  :func:`precompute.visibility.heightfield` ``block=``), then one task for
  the stages that need the whole visibility (shadow and curvature ellipses,
  illumination, indirect light per region, the BRDF table);
* **mesh presets** — the BRDF table and the BTF in blocks of
  :data:`LIGHT_BLOCK` lights (the transport's own light batch,
  :meth:`precompute.measure.meshgonio.MeshGonio.radiance`, so every light
  goes through exactly the sums it goes through in a local bake), the
  SVBRDF's acquisition (a BTF of its own, thesis 8.3) in blocks of
  :data:`LIGHT_BLOCK` lights and then its fit, the knit volume as a task
  of its own, and one task for the surface products (surface samples,
  their visibility, shadow fractions).

Views are not split: the transport gathers all views of a light batch in
one matrix product, whose rounding may depend on how many views it holds;
split at lights the merged bundle is byte-identical to a local bake.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .. import presets
from ..bake.jobs import mesh_setting
from ..core.errors import InputError
from ..fitting.acquire import DEFAULT_LIGHTS as SVBRDF_LIGHTS

#: Directions per visibility task of a heightfield preset.
VISIBILITY_BLOCK = 32

#: Lights per BRDF or BTF task of a mesh preset: the light batch of ``MeshGonio.radiance``
#: (tests/precompute/test_batch_plan.py checks the two agree).
LIGHT_BLOCK = 16

#: Block kinds, in the order a preset's blocks are listed.
KINDS = ("visibility", "rest", "brdf", "btf", "svbrdf_btf", "svbrdf", "volume", "surface")

#: Block kind → the kind of the blocks whose results it merges (it runs after them).
DEPENDS = {"rest": "visibility", "svbrdf": "svbrdf_btf"}


@dataclass(frozen=True)
class Block:
    """One task of a preset's bake.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    index : int
        Position among the blocks of this kind.
    lo, hi : int
        The directions (``visibility``) or lights (``brdf``, ``btf``)
        ``[lo, hi)`` of the block; 0, 0 for whole stages.
    """

    kind: str
    index: int = 0
    lo: int = 0
    hi: int = 0

    @property
    def name(self) -> str:
        """File stem of the block in the work directory (``btf-002``)."""
        return f"{self.kind}-{self.index:03d}"


@dataclass(frozen=True)
class PresetPlan:
    """What a batch bake does for one preset.

    Attributes
    ----------
    name : str
        The preset's name (its bundle is ``NAME.loom``).
    preset : str
        Absolute path of the preset file (workers read it there).
    digest : str
        SHA-256 of the preset (:meth:`precompute.presets.Preset.digest`).
    kind : {"heightfield", "mesh"}
    out : Path
        The bundle.
    blocks : tuple of Block
        Every task; a block of a kind in :data:`DEPENDS` (``rest``,
        ``svbrdf``) merges the blocks of the kind it names, every other
        block stands alone.
    """

    name: str
    preset: str
    digest: str
    kind: str
    out: Path
    blocks: tuple

    @property
    def key(self) -> str:
        """``NAME-DIGEST12``: the preset's folder in the work directory and its task keys."""
        return f"{self.name}-{self.digest[:12]}"

    def of_kind(self, kind: str) -> tuple:
        """The blocks of one kind, in order."""
        return tuple(b for b in self.blocks if b.kind == kind)


def spans(count: int, size: int) -> list:
    """``[(lo, hi), …]`` covering ``range(count)`` in consecutive runs of ``size`` (the last may be shorter)."""
    if count < 1 or size < 1:
        raise InputError(f"cannot split {count} items into blocks of {size}")
    return [(lo, min(count, lo + size)) for lo in range(0, count, size)]


def numbered(kind: str, runs) -> list:
    """Blocks of ``kind`` for the ``(lo, hi)`` runs, numbered from 0."""
    return [Block(kind, i, lo, hi) for i, (lo, hi) in enumerate(runs)]


def preset_blocks(preset, *, visibility_block: int = VISIBILITY_BLOCK) -> tuple:
    """The blocks of a loaded preset (see the module docstring).

    Parameters
    ----------
    preset : Preset
    visibility_block : int
        Directions per visibility task.

    Returns
    -------
    tuple of Block
    """
    s = preset.bake
    if getattr(preset, "kind", "heightfield") == "heightfield":
        return tuple(numbered("visibility", spans(int(s.directions), visibility_block)) + [Block("rest")])
    blocks = numbered("brdf", spans(int(s.brdf_lights), LIGHT_BLOCK))
    blocks += numbered("btf", spans(mesh_setting(s, "btf_lights"), LIGHT_BLOCK))
    if getattr(s, "svbrdf", False):  # the acquisition's BTF by light blocks, then the fit
        blocks += numbered("svbrdf_btf", spans(SVBRDF_LIGHTS, LIGHT_BLOCK)) + [Block("svbrdf")]
    if getattr(s, "volume", False):
        blocks.append(Block("volume"))
    blocks.append(Block("surface"))
    return tuple(blocks)


def plan_preset(path, out_dir, *, visibility_block: int = VISIBILITY_BLOCK) -> PresetPlan:
    """The plan of the preset file ``path`` for a batch into ``out_dir``.

    Raises
    ------
    LoomlightError
        For a preset that does not load (the batch reports it and goes on).
    """
    p = Path(path).absolute()
    loaded = presets.load(p)
    kind = "heightfield" if getattr(loaded, "kind", "heightfield") == "heightfield" else "mesh"
    return PresetPlan(name=loaded.name, preset=str(p), digest=loaded.digest(), kind=kind,
                      out=Path(out_dir) / f"{loaded.name}.loom",
                      blocks=preset_blocks(loaded, visibility_block=visibility_block))


def duplicate_names(plans) -> dict:
    """Preset name → the files that share it, for names more than one plan has (they would share a bundle)."""
    seen: dict = {}
    for plan in plans:
        seen.setdefault(plan.name, []).append(plan.preset)
    return {k: v for k, v in seen.items() if len(v) > 1}

