"""The SVBRDF atlas inside Blender: the one image the "SVBRDF Cloth" group reads.

A bundle baked with the ``svbrdf_grid`` product (every ``svbrdf`` fit since
issue 16) holds the atlas ready: applying the material checks the entry and
the file's header and loads the image, nothing is computed. For another
view grid, or a bundle fitted before the product existed, the bundle's
``svbrdf`` product is read and prepared for the group
(``precompute.shading.SVBRDFCloth``: view tables fitted to the view grid,
ambient responses, every level in one mip-chain atlas) only when no cached
atlas of this bake exists — the atlas is a derived float image beside the
bundle (:func:`.bundle_images.derived_image`: written once atomically,
reused while the bundle is unchanged, computed again after a rebake,
external unless packed).
"""

from ...precompute.bundle.products import svbrdf_grid as svbrdf_grid_codec
from ...precompute.shading import SVBRDFAtlas, SVBRDFCloth, read_svbrdf
from .bundle_images import check_header, derived_image, load_images


def stored_layout(b, grid=None):
    """The layout of bundle ``b``'s stored ``svbrdf_grid`` atlas, or None where it has none for view grid ``grid``.

    The entry's keys and the file's header are checked (BundleError, one line, for a broken one); no
    pixels are read. ``grid`` None takes the stored grid.
    """
    entry = b.products.get(svbrdf_grid_codec.NAME)
    if "svbrdf" not in b.products or entry is None or (grid is not None and int(grid) != int(entry["grid_views"])):
        return None
    lay = svbrdf_grid_codec.layout(b, entry)
    check_header(b, b.path / entry["file"], lay.size[::-1], f"products.{svbrdf_grid_codec.NAME}.file")
    return lay


def svbrdf_image(b, grid=None):
    """The atlas image of bundle ``b`` and its layout: (bpy.types.Image, ``precompute.shading.SVBRDFAtlas``).

    Parameters
    ----------
    b : precompute.bundle.Bundle
        BundleError (one line) for a bundle without an ``svbrdf`` product or a broken one,
        before any data-block changes.
    grid : int, optional
        Side of the view grid (default: the stored atlas's, else
        ``precompute.shading.svbrdf_cloth.view_grid``'s).

    Returns
    -------
    (bpy.types.Image, SVBRDFAtlas)
        Float RGBA, Non-Color, ``layout.size`` texels.
    """
    layout = stored_layout(b, grid)
    if layout is not None:  # made at bake time: only loaded
        name = b.products[svbrdf_grid_codec.NAME]["file"]
        return load_images(b, [name])[name], layout
    svbrdf = read_svbrdf(b)
    layout = SVBRDFAtlas.of(svbrdf, grid)
    files = "+".join(level["parameters"] for level in b.products["svbrdf"]["levels"])
    width, height = layout.size
    image = derived_image(b, f"svbrdf:{files}#grid{layout.grid_views}",
                          lambda: SVBRDFCloth.from_svbrdf(svbrdf, layout.grid_views).atlas(),
                          name=f"{b.name}/svbrdf_grid{layout.grid_views}", shape=(height, width))
    return image, layout
