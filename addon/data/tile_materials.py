"""Materials of tile objects: one Blender material per material id, and the micro BRDF read back.

A tile's material is ``"Loomlight <tile> <name>"`` with the preset's albedo
as its colour and the preset's lobe stored as JSON (:data:`MICRO_BRDF_PROP`),
so a later bake of the (possibly recoloured) tile object can write its
``[[materials]]`` back (:func:`micro_brdf_of`).
"""

import json

import bpy

#: Custom property of a material: the tile's own name of the material ("warp").
MATERIAL_NAME_PROP = "loomlight_material"
#: Custom property of a tile material: its micro BRDF lobe as JSON (specular, exponent, lobe).
MICRO_BRDF_PROP = "loomlight_micro_brdf"


def ensure_material(prefix: str, name: str, albedo, spec=None) -> bpy.types.Material:
    """The material ``"Loomlight <prefix> <name>"``, created with ``albedo`` unless it exists.

    An existing material is reused as it is (the user may have edited it).
    ``spec`` (a preset's MaterialSpec) adds its lobe as :data:`MICRO_BRDF_PROP`,
    which a later bake of the tile reads back (:func:`micro_brdf_of`).
    """
    full = f"Loomlight {prefix} {name}"
    mat = bpy.data.materials.get(full)
    if mat is not None and mat.library is None:
        return mat
    mat = bpy.data.materials.new(full)
    rgba = (*(float(c) for c in albedo), 1.0)
    mat.diffuse_color = rgba
    mat[MATERIAL_NAME_PROP] = str(name)
    if spec is not None:
        mat[MICRO_BRDF_PROP] = json.dumps({"specular": float(spec.specular), "exponent": float(spec.exponent),
                                           "lobe": str(spec.lobe)})
    if mat.node_tree is None:
        mat.use_nodes = True  # Blender < 5 creates materials without nodes
    tree = mat.node_tree
    if tree is not None:
        for node in tree.nodes:
            if node.bl_idname == "ShaderNodeBsdfPrincipled":
                node.inputs["Base Color"].default_value = rgba
    return mat


def micro_brdf_of(mat, name: str) -> dict:
    """A preset ``[[materials]]`` entry (as a dict) for a tile's Blender material.

    The albedo is the material's current colour (Principled Base Color, else
    the viewport colour), so a recoloured tile bakes in its new colours; the
    lobe comes from :data:`MICRO_BRDF_PROP` when the material was made from a
    preset, else a matte default. Albedo + specular is kept ≤ 1.
    """
    lobe = {"specular": 0.0, "exponent": 20.0, "lobe": "phong"}
    if mat is None:
        return {"name": name, "albedo": [0.8, 0.8, 0.8], **lobe}
    colour = tuple(mat.diffuse_color)[:3]
    tree = mat.node_tree
    if tree is not None:
        node = next((n for n in tree.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled"), None)
        if node is not None and not node.inputs["Base Color"].is_linked:
            colour = tuple(node.inputs["Base Color"].default_value)[:3]
    stored = mat.get(MICRO_BRDF_PROP)
    if isinstance(stored, str):
        try:
            lobe.update({k: v for k, v in json.loads(stored).items() if k in lobe})
        except ValueError:
            pass
    ks = min(max(float(lobe["specular"]), 0.0), 1.0)
    albedo = [min(max(float(c), 0.0), 1.0 - ks) for c in colour]
    return {"name": name, "albedo": albedo, "specular": ks, "exponent": float(lobe["exponent"]),
            "lobe": str(lobe["lobe"])}


#: Albedo of material ids without a preset material (linear Rec.709).
PALETTE = ((0.80, 0.74, 0.62), (0.10, 0.16, 0.42), (0.62, 0.10, 0.08), (0.80, 0.80, 0.80), (0.20, 0.45, 0.20))


def tile_materials(prefix: str, names, preset, count: int) -> list:
    """Blender materials for material ids 0..count-1 (:func:`ensure_material`).

    Parameters
    ----------
    prefix : str
        The tile's name, in the material names.
    names : sequence of str
        The tile's own material names (used where the preset has no material).
    preset : precompute.presets.Preset or None
        Its ``materials`` give names, colours and lobes where it has them;
        other ids get a :data:`PALETTE` colour.
    count : int
        Number of material ids.

    Returns
    -------
    list of bpy.types.Material
    """
    specs = tuple(getattr(preset, "materials", ())) if preset is not None else ()
    mats = []
    for k in range(count):
        spec = specs[k] if k < len(specs) else None
        if spec is not None:
            name, albedo = spec.name, spec.albedo
        else:
            name = names[k] if k < len(names) and names[k] else f"material {k}"
            albedo = PALETTE[k % len(PALETTE)]
        mats.append(ensure_material(prefix, name, albedo, spec))
    return mats
