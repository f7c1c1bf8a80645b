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
  :data:`LIGHT_BLOCK` lights and then its fit, the knit volume in the
  parts of :mod:`precompute.volume.parts` (below), and one task for the
  surface products (surface samples, their visibility, shadow fractions);
* **knit volumes** (``[bake] volume = true``, or every preset of a
  ``batch --volume``, which makes the ``volume`` command's bundles) —
  voxel slabs of :data:`~precompute.volume.parts.SLAB_ROWS` grid rows, one
  task stacking them into level 0 and its mips, the shadow transmittances
  in blocks of :data:`~precompute.volume.parts.SHADOW_BLOCK` traced
  directions, one task weighting them into every level's shadow
  fractions, and each order of the scattering pass (if asked for) in
  blocks of :data:`~precompute.volume.parts.SCATTER_LAYERS` layers, each
  taking the whole previous order: exactly the parts a local build runs
  one after the other.

Views are not split: the transport gathers all views of a light batch in
one matrix product, whose rounding may depend on how many views it holds;
split at lights the merged bundle is byte-identical to a local bake.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .. import presets
from ..bake.jobs import mesh_setting
from ..fitting.acquire import DEFAULT_LIGHTS as SVBRDF_LIGHTS
from ..volume import VolumeSettings
from ..volume.job import require_yarns
from ..volume.parts import scatter_spans, shadow_spans, slab_spans, spans

#: Directions per visibility task of a heightfield preset.
VISIBILITY_BLOCK = 32

#: Lights per BRDF or BTF task of a mesh preset: the light batch of ``MeshGonio.radiance``
#: (tests/precompute/test_batch_plan.py checks the two agree).
LIGHT_BLOCK = 16

#: The knit volume's block kinds, in order (:mod:`precompute.volume.parts`).
VOLUME_KINDS = ("volume_slab", "volume_grid", "volume_shadow", "volume_lit", "volume_scatter")

#: Block kinds, in the order a preset's blocks are listed.
KINDS = ("visibility", "rest", "brdf", "btf", "svbrdf_btf", "svbrdf") + VOLUME_KINDS + ("surface",)

#: Block kind → the kinds of the blocks whose results it takes, in that order (it runs after them).
DEPENDS = {"rest": ("visibility",), "svbrdf": ("svbrdf_btf",), "volume_grid": ("volume_slab",),
           "volume_shadow": ("volume_grid",), "volume_lit": ("volume_grid", "volume_shadow"),
           "volume_scatter": ("volume_lit",)}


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
        The directions (``visibility``), lights (``brdf``, ``btf``), grid
        rows (``volume_slab``), traced shadow directions (``volume_shadow``)
        or layers of level 0 (``volume_scatter``) ``[lo, hi)`` of the
        block; 0, 0 for whole stages.
    order : int
        The scattering order b of a ``volume_scatter`` block (it takes the
        blocks of order b − 1); 0 for every other block.
    """

    kind: str
    index: int = 0
    lo: int = 0
    hi: int = 0
    order: int = 0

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
    kind : {"heightfield", "mesh", "volume"}
        ``volume``: the knit volume alone (``batch --volume``, the ``volume`` command's bundle).
    out : Path
        The bundle.
    blocks : tuple of Block
        Every task; a block of a kind in :data:`DEPENDS` (``rest``,
        ``svbrdf``, the volume's merging parts) takes the blocks of the
        kinds it names, every other block stands alone.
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


def inputs_of(plan: PresetPlan, block: Block) -> tuple:
    """The blocks of ``plan`` whose results ``block`` takes, in order (none for a block that stands alone).

    Those of the kinds :data:`DEPENDS` names; a scattering block of order
    b > 0 takes the lit grid and the blocks of order b − 1.
    """
    if block.kind == "volume_scatter" and block.order > 0:
        before = tuple(b for b in plan.of_kind("volume_scatter") if b.order == block.order - 1)
        return plan.of_kind("volume_lit") + before
    return tuple(b for kind in DEPENDS.get(block.kind, ()) for b in plan.of_kind(kind))


def numbered(kind: str, runs) -> list:
    """Blocks of ``kind`` for the ``(lo, hi)`` runs, numbered from 0."""
    return [Block(kind, i, lo, hi) for i, (lo, hi) in enumerate(runs)]


def preset_blocks(preset, *, visibility_block: int = VISIBILITY_BLOCK, volume_only: bool = False) -> tuple:
    """The blocks of a loaded preset (see the module docstring).

    Parameters
    ----------
    preset : Preset
    visibility_block : int
        Directions per visibility task.
    volume_only : bool
        Only the knit volume's blocks (``batch --volume``).

    Returns
    -------
    tuple of Block
    """
    s = preset.bake
    if volume_only:
        return volume_blocks(preset)
    if getattr(preset, "kind", "heightfield") == "heightfield":
        return tuple(numbered("visibility", spans(int(s.directions), visibility_block)) + [Block("rest")])
    blocks = numbered("brdf", spans(int(s.brdf_lights), LIGHT_BLOCK))
    blocks += numbered("btf", spans(mesh_setting(s, "btf_lights"), LIGHT_BLOCK))
    if getattr(s, "svbrdf", False):  # the acquisition's BTF by light blocks, then the fit
        blocks += numbered("svbrdf_btf", spans(SVBRDF_LIGHTS, LIGHT_BLOCK)) + [Block("svbrdf")]
    if getattr(s, "volume", False):
        blocks += volume_blocks(preset)
    blocks.append(Block("surface"))
    return tuple(blocks)


def volume_blocks(preset) -> list:
    """The knit volume's blocks of a knit (or weave) preset, cut where a local build cuts them.

    Raises
    ------
    InputError
        A preset without strands (heightfield, mesh file).
    """
    require_yarns(preset)
    v = preset.volume or VolumeSettings()  # as volume_job and the volume command take it
    blocks = numbered("volume_slab", slab_spans(v)) + [Block("volume_grid")]
    blocks += numbered("volume_shadow", shadow_spans(v)) + [Block("volume_lit")]
    runs = scatter_spans(v)
    for b in range(int(v.scatter_bounces) if runs else 0):  # order by order, each after the one before
        blocks += [Block("volume_scatter", b * len(runs) + i, lo, hi, b) for i, (lo, hi) in enumerate(runs)]
    return blocks


def plan_preset(path, out_dir, *, visibility_block: int = VISIBILITY_BLOCK, volume_only: bool = False) -> PresetPlan:
    """The plan of the preset file ``path`` for a batch into ``out_dir``.

    ``volume_only``: the preset's knit volume alone, the bundle the
    ``volume`` command makes of it (``batch --volume``).

    Raises
    ------
    LoomlightError
        For a preset that does not load, or (``volume_only``) has no
        strands (the batch reports it and goes on).
    """
    p = Path(path).absolute()
    loaded = presets.load(p)
    kind = "heightfield" if getattr(loaded, "kind", "heightfield") == "heightfield" else "mesh"
    return PresetPlan(name=loaded.name, preset=str(p), digest=loaded.digest(), kind="volume" if volume_only else kind,
                      out=Path(out_dir) / f"{loaded.name}.loom",
                      blocks=preset_blocks(loaded, visibility_block=visibility_block, volume_only=volume_only))


def duplicate_names(plans) -> dict:
    """Preset name → the files that share it, for names more than one plan has (they would share a bundle)."""
    seen: dict = {}
    for plan in plans:
        seen.setdefault(plan.name, []).append(plan.preset)
    return {k: v for k, v in seen.items() if len(v) > 1}

