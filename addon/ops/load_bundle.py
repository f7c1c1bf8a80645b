"""``loomlight.load_bundle``: load a bundle (NAME.loom) as the scene's, refreshing its materials.

Materials whose bundle moved are repaired first (:mod:`..data.relocate`):
those of a missing bundle with the loaded one's directory name point at it,
other missing bundles are looked for by name; the ones still missing get
one warning each.

No ``from __future__ import annotations``: Blender reads the operator's annotations.
"""

import bpy
from bpy.props import StringProperty

from ...precompute import bundle as bundlemod
from ...precompute.core.errors import LoomlightError
from ..data.bundles import absolute, stored
from ..data.relocate import relocate_missing, relocate_to
from ..data.settings import path_property
from ..nodes.materials import check_heightfield_bundle, material_kind, refresh_materials
from .safety import guarded


class LOOMLIGHT_OT_load_bundle(bpy.types.Operator):
    """Load a Loomlight bundle (NAME.loom) to make cloth materials from"""

    bl_idname = "loomlight.load_bundle"
    bl_label = "Load Bundle"
    bl_options = {'REGISTER', 'UNDO'}

    filepath: path_property("Bundle", "A NAME.loom folder, or its bundle.json")
    filter_glob: StringProperty(default="bundle.json", options={'HIDDEN'})

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    @guarded
    def execute(self, context):
        raw = self.filepath.strip()
        if not raw:
            self.report({'ERROR'}, "choose a bundle (a NAME.loom folder or its bundle.json)")
            return {'CANCELLED'}
        try:
            path = absolute(raw)
            if path.name == bundlemod.MANIFEST:
                path = path.parent
            b = bundlemod.open(path)
            b.verify()
            # Every map its material samples, read in full: a broken bundle is never stored in the scene.
            if material_kind(b) == 'BTF':
                b.btf  # noqa: B018 - reads and checks the BTF
            elif material_kind(b) == 'SVBRDF':
                b.product("svbrdf")  # reads and checks the fitted SVBRDF
            elif material_kind(b) == 'VOLUME':
                b.volume  # noqa: B018 - reads and checks the knit volume
            else:
                check_heightfield_bundle(b)
            moved = relocate_to(b)  # a moved bundle loaded from its new place: repair in place
            # Materials of this bundle are refreshed first: if that fails, the bundle stays unloaded.
            count = refresh_materials(b, context.scene)
        except LoomlightError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        context.scene.loomlight.bundle_path = stored(b.path)
        _found, still = relocate_missing(context.scene)
        for missing in still:
            self.report({'WARNING'}, missing.message())
        extra = f", refreshed {count} material(s)" if count else ""
        extra += f" (relocated from its old place: {moved})" if moved else ""
        self.report({'INFO'}, f"loaded bundle {b.name} ({', '.join(b.products)}){extra}")
        return {'FINISHED'}


classes = (LOOMLIGHT_OT_load_bundle,)
