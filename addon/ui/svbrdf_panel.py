"""The SVBRDF lines of the material box: the fitted levels and the footprint's filter bias (thesis 8.5.3)."""

from ..nodes.svbrdf_cloth import BUILDER


def draw_svbrdf(box, nodes) -> None:
    """What an SVBRDF Cloth material does with its levels, and its Filter Bias (on the group node)."""
    node = next((n for n in nodes if n.node_tree is not None and n.node_tree.get("loomlight_builder") == BUILDER),
                None)
    if node is None:
        return
    resolution, grid, levels, lobes = (int(x) for x in node.node_tree.get("loomlight_svbrdf", (0, 0, 1, 0)))
    box.label(text=f"SVBRDF: {resolution}² points, {lobes} lobe(s), {levels} fitted level(s), "
                   f"{grid}×{grid} view grid", icon='MOD_CLOTH')
    if "Filter Bias" in node.inputs:
        row = box.row(align=True)
        row.label(text="Level per pixel from the footprint")
        row.prop(node.inputs["Filter Bias"], "default_value", text="Filter Bias")
