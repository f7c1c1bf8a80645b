"""The Loomlight panel's "Cloth Asset Library" box: where the library is, or how to build it; Fit to Garment."""

from ..data.asset_library import status
from ..nodes.asset_inputs import FITTED, portable_materials

__all__ = ["draw_asset_library"]


def draw_asset_library(layout, context) -> None:
    """Draw the box into ``layout``: the library's status line and, for a dropped material, Fit to Garment."""
    box = layout.box()
    box.label(text="Cloth Asset Library", icon='ASSET_MANAGER')
    text, icon = status()
    box.label(text=text, icon=icon)
    obj = context.object
    if obj is not None and obj.type == 'MESH' and portable_materials(obj):
        row = box.row()
        row.operator("loomlight.fit_cloth_asset", icon='MOD_CLOTH')
        if not obj.get(FITTED):
            box.label(text="Not fitted yet: library defaults (1 m per UV unit, preview light)", icon='ERROR')
