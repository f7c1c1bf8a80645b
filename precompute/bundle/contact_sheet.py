"""A PNG contact sheet of a bundle's maps, for people to look at what was baked.

Panels (those the bundle has): height, normals, albedo; visibility textures
S_i for a few directions (hit UV as red/green, black where the ray
escaped); shadows for three light directions, interpolated (a) and ellipse
(b); direct light, direct + indirect, and indirect alone for the first baked
light. Radiance panels share one exposure so they compare directly.

Mesh bundles (weave, knit, mesh file): BTF images of one period for a few
(view, light) pairs over the sheet's background (alpha = coverage), the
BRDF table (rows lights, columns views), the surface normals, the fraction
of each sample's visibility rays that are blocked and the shadow fractions
for two lights (per atlas texel, or per vertex-table entry laid out in
the rows of a square image, entry e at row e // W).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core import atomic
from ..core.images import write_image
from ..core.signals import deferred_cancel
from ..visibility.shadows import ellipses as shadows
from .reader import Bundle, open as open_bundle

PANEL = 160
LABEL = 30
PAD = 8
COLUMNS = 5
BACKGROUND = 0.12


def _srgb(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def _gray(a: np.ndarray) -> np.ndarray:
    return np.repeat(a[..., None], 3, axis=-1)


def _normalize(a: np.ndarray) -> np.ndarray:
    lo, hi = float(np.min(a)), float(np.max(a))
    return (a - lo) / (hi - lo) if hi > lo else np.zeros_like(a)


def _panel_image(img: np.ndarray) -> np.ndarray:
    """Bottom-up (H,W,3) display values in [0,1] → top-down PANEL×PANEL (nearest scaling)."""
    h, w = img.shape[:2]
    s = PANEL / max(h, w)
    rows = np.minimum((np.arange(int(h * s)) / s).astype(int), h - 1)
    cols = np.minimum((np.arange(int(w * s)) / s).astype(int), w - 1)
    # Unused panel area (non-square tiles) keeps the sheet's background.
    out = np.full((PANEL, PANEL, 3), BACKGROUND, np.float32)
    big = img[rows][:, cols][::-1]
    out[: big.shape[0], : big.shape[1]] = big
    return out


def _sample_image(b: Bundle, values: np.ndarray) -> np.ndarray:
    """Per-sample values (T,C) of a mesh bundle as an image: its atlas, or the vertex-table layout."""
    s = b.surface
    v = np.asarray(values).reshape(s.n_samples, -1)
    if s.kind == "atlas":
        return v.reshape(tuple(s.shape) + (v.shape[1],))
    # Entries in rows of a square-ish image for display (the bundle's table images are 1024 wide).
    w = int(np.ceil(np.sqrt(len(v))))
    out = np.full((-(-len(v) // w) * w, v.shape[1]), BACKGROUND, np.float32)
    out[: len(v)] = v
    return out.reshape(-1, w, v.shape[1])


def mesh_panels(b: Bundle) -> list[tuple[str, np.ndarray]]:
    """The panels of a mesh bundle (see the module notes)."""
    out = []
    radiance = []
    if "btf" in b.products:
        t = b.btf
        nv, nl = len(t.views), len(t.lights)
        pairs = sorted({(0, 0), (nv // 2, nl // 2), (nv - 1, 0), (0, nl - 1), (nv - 1, nl - 1)})
        for vi, li in pairs[:4]:
            img = t.images[vi, li]
            v, l = t.views[vi], t.lights[li]
            title = (f"BTF v{vi} {np.degrees(np.arccos(np.clip(v[2], -1, 1))):.0f}° "
                     f"l{li} {np.degrees(np.arccos(np.clip(l[2], -1, 1))):.0f}°")
            radiance.append((title, img))
    if radiance:
        scale = 1.0 / max(float(np.percentile(np.concatenate([im[..., :3].ravel() for _, im in radiance]), 99.5)),
                          1e-6)
        for title, img in radiance:
            rgb = _srgb(img[..., :3] * scale) + (1.0 - img[..., 3:4]) * BACKGROUND
            out.append((title, np.clip(rgb, 0.0, 1.0)))
    if "brdf" in b.products:
        vals = b.brdf.values
        out.append((f"BRDF {vals.shape[0]} lights x {vals.shape[1]} views",
                    _srgb(vals / max(float(np.percentile(vals, 99.5)), 1e-6))))
    if "surface" in b.products:
        s = b.surface
        n = np.where(s.valid[:, None], s.normals * 0.5 + 0.5, BACKGROUND)
        out.append((f"normals ({'atlas' if s.kind == 'atlas' else 'vertex table'})", _sample_image(b, n)))
    if "visibility" in b.products:
        vis = b.visibility
        frac = vis.blocked_fraction()
        out.append((f"blocked rays (mean {frac[b.surface.valid].mean():.2f})", _gray(_sample_image(b, frac)[..., 0])))
    if "shadow_fractions" in b.products:
        f = b.shadow_fractions
        for l in (np.array([0.9, 0.0, 0.45]), np.array([0.2, 0.2, 0.96])):
            l = l / np.linalg.norm(l)
            out.append((f"shadow fractions elev {np.degrees(np.arcsin(l[2])):.0f}",
                        _gray(_sample_image(b, f.evaluate(l))[..., 0])))
    if not out:
        out.append(("(no images)", np.full((4, 4, 3), BACKGROUND, np.float32)))
    return out


def panels(b: Bundle) -> list[tuple[str, np.ndarray]]:
    """(title, bottom-up display image (H,W,3) in [0,1]) for each panel of the sheet."""
    if b.is_mesh:
        return mesh_panels(b)
    out = []
    out.append(("height", _gray(_normalize(b.height))))
    out.append(("normals", b.normals * 0.5 + 0.5))
    if "material" in b.products:
        out.append(("albedo (sRGB)", _srgb(b.material["albedo"])))
    vis = b.visibility if "visibility" in b.products else None
    if vis is not None:
        up = np.nonzero(vis.directions[:, 2] > 0)[0]
        for elev in (10.0, 30.0, 60.0):
            target = np.sin(np.radians(elev))
            k = up[np.argmin(np.abs(vis.directions[up, 2] - target))]
            uv = np.nan_to_num(vis.hit_uv[k], nan=0.0)
            img = np.concatenate([uv, np.zeros(uv.shape[:2] + (1,), np.float32)], axis=-1)
            img[vis.escaped[k]] = 0.0
            d = vis.directions[k]
            out.append((f"S_{k} ({d[0]:+.2f},{d[1]:+.2f},{d[2]:+.2f})", img))
    lights = [np.array(v) / np.linalg.norm(v) for v in ((0.9, 0.0, 0.45), (-0.3, 0.7, 0.65), (0.2, 0.2, 0.96))]
    if vis is not None:
        for l in lights:
            out.append((f"shadow (a) elev {np.degrees(np.arcsin(l[2])):.0f}", _gray(shadows.interpolated(vis, l))))
    if "shadow_ellipses" in b.products:
        ell = b.ellipses
        for l in lights:
            out.append((f"shadow (b) elev {np.degrees(np.arcsin(l[2])):.0f}", _gray(ell.test(l).astype(np.float32))))
    if "illumination" in b.products:
        m = b.illumination[0]
        scale = 1.0 / max(float(np.percentile(m["total"], 99.5)), 1e-6)
        ind = m["total"] - m["direct"]
        out.append(("direct", _srgb(m["direct"] * scale)))
        out.append(("direct + indirect", _srgb(m["total"] * scale)))
        iscale = 1.0 / max(float(np.percentile(ind, 99.5)), 1e-6)
        out.append((f"indirect ×{iscale / scale:.1f}", _srgb(ind * iscale)))
    return out


def check_output(png_path) -> Path:
    """Check, before any work, that a contact sheet can be written at ``png_path``.

    See :func:`precompute.core.atomic.check_file` (also removes stale
    temporary siblings of the sheet left by killed runs).

    Returns
    -------
    Path
        The absolute path that will be written (a symlink's target).
    """
    return atomic.check_file(png_path)


def write(bundle_path, png_path) -> Path:
    """Write the contact sheet of a bundle to ``png_path`` atomically; returns the path.

    Parameters
    ----------
    bundle_path : str or os.PathLike
        ``NAME.loom``.
    png_path : str or os.PathLike
        The PNG to write (replaced whole, or left as it was on an error).

    Returns
    -------
    Path
        ``png_path``.

    Raises
    ------
    BundleError
        The bundle cannot be read.
    WriteError
        The PNG cannot be written (``cannot write PATH: REASON``).
    """
    with deferred_cancel():  # a cancel inside nanobind's type set-up aborts the process
        import OpenImageIO as oiio

    target = check_output(png_path)
    b = open_bundle(bundle_path)
    items = panels(b)
    cols = min(COLUMNS, len(items))
    rows = int(np.ceil(len(items) / cols))
    cw = PANEL + 2 * PAD
    ch = PANEL + LABEL + 2 * PAD
    title_h = 36
    canvas = np.full((title_h + rows * ch, cols * cw, 3), BACKGROUND, np.float32)
    for n, (_, img) in enumerate(items):
        r, c = divmod(n, cols)
        y0 = title_h + r * ch + LABEL + PAD
        x0 = c * cw + PAD
        canvas[y0:y0 + PANEL, x0:x0 + PANEL] = _panel_image(np.asarray(img, np.float32)[..., :3])
    buf = oiio.ImageBuf(oiio.ImageSpec(canvas.shape[1], canvas.shape[0], 3, "float"))
    buf.set_pixels(oiio.ROI(0, canvas.shape[1], 0, canvas.shape[0], 0, 1, 0, 3), canvas)
    t = b.tile
    if b.is_mesh:
        kind = {"vertices": "vertex-table", "atlas": "atlas"}.get(t.get("discretization"), "no")
        head = (f"{b.name}: mesh of {t.get('faces')} triangles, {kind} samples, "
                f"{len(b.directions)} directions, period {t['extent'][0]:g}x{t['extent'][1]:g}")
    else:
        head = (f"{b.name}: {t['resolution'][0]}x{t['resolution'][1]} texels, "
                f"{len(b.directions)} directions, extent {t['extent'][0]:g}x{t['extent'][1]:g}")
    oiio.ImageBufAlgo.render_text(buf, PAD, 24, head, 18, "", (1.0, 1.0, 1.0))
    for n, (title, _) in enumerate(items):
        r, c = divmod(n, cols)
        oiio.ImageBufAlgo.render_text(buf, c * cw + PAD, title_h + r * ch + PAD + 16, title, 13, "",
                                      (0.9, 0.9, 0.9))
    # Written through write_image (not ImageBuf.write, which reports a PNG truncated by a full disk as written).
    pixels = np.asarray(buf.get_pixels(oiio.FLOAT), np.float32).reshape(canvas.shape)
    try:
        write_image(str(target), pixels[::-1], dtype="uint8")
    except atomic.WriteError as exc:
        raise atomic.WriteError(png_path, exc.why) from None
    return Path(png_path)
