"""The SVBRDF atlas inside Blender: the one image the "SVBRDF Cloth" group reads.

The bundle's ``svbrdf`` product (parameter and table atlases per level) is
read and checked on every apply; preparing it for the group
(``precompute.shading.SVBRDFCloth``: view tables fitted to the view grid,
ambient responses, every level in one mip-chain atlas) is done only when no
cached atlas of this bake exists — the atlas is a derived float image
beside the bundle (:func:`.bundle_images.derived_image`: reused while the
bundle is unchanged, computed again after a rebake, external unless packed).
"""

from ...precompute.shading import SVBRDFAtlas, SVBRDFCloth, read_svbrdf
from .bundle_images import derived_image


def svbrdf_image(b, grid=None):
    """The atlas image of bundle ``b`` and its layout: (bpy.types.Image, ``precompute.shading.SVBRDFAtlas``).

    Parameters
    ----------
    b : precompute.bundle.Bundle
        BundleError (one line) for a bundle without an ``svbrdf`` product or a broken one,
        before any data-block changes.
    grid : int, optional
        Side of the view grid (default ``precompute.shading.svbrdf_cloth.view_grid``'s).

    Returns
    -------
    (bpy.types.Image, SVBRDFAtlas)
        Float RGBA, Non-Color, ``layout.size`` texels.
    """
    svbrdf = read_svbrdf(b)
    layout = SVBRDFAtlas.of(svbrdf, grid)
    files = "+".join(level["parameters"] for level in b.products["svbrdf"]["levels"])
    width, height = layout.size
    image = derived_image(b, f"svbrdf:{files}#grid{layout.grid_views}",
                          lambda: SVBRDFCloth.from_svbrdf(svbrdf, layout.grid_views).atlas(),
                          name=f"{b.name}/svbrdf_grid{layout.grid_views}", shape=(height, width))
    return image, layout
