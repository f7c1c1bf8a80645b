"""Checks and preparation of a mesh tile before discretization, shared by atlases and vertex tables.

A prepared mesh has no degenerate triangles, a unit normal per vertex
(computed where missing, shared across periodic twins) and, when periodic,
is one repeat of the pattern whose open border edges all have twins.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.vectors import face_areas, face_cross
from ..geometry.checks import boundary_edges, weld_modulo_period
from ..geometry.tile import MeshTile

__all__ = ["DEFAULT_TOL", "MAX_EXTENT_PERIODS", "any_tangent", "edge_lengths", "periodic_twins", "prepare_mesh",
           "ray_lift", "tile_scale", "vertex_normals"]

#: Relative tolerance (of the tile size) for welding periodic twins and
#: detecting degenerate triangles.
DEFAULT_TOL = 1e-6

#: A periodic mesh may span at most this many periods in x and y
#: (overhanging geometry continuing into the neighbours is fine — a single
#: knit course's loops reach about 2.1 course spacings; a mesh of three or
#: more repeats is not one tile).
MAX_EXTENT_PERIODS = 2.5


def tile_scale(mesh: MeshTile) -> float:
    """Size of a tile in scene units: its largest period, or the extent of an isolated mesh (1 if empty)."""
    ext = np.ptp(mesh.vertices, axis=0) if len(mesh.vertices) else np.zeros(3)
    s = float(np.max(mesh.period)) if mesh.period is not None else float(np.max(ext))
    return s if s > 0 else 1.0


def periodic_twins(mesh: MeshTile, tol: float) -> np.ndarray:
    """(V,) int64 canonical index per vertex: copies of a vertex across the tile border share one.

    Uses :func:`precompute.geometry.checks.weld_modulo_period` (open-edge
    vertices equal up to whole periods, or coincident for an isolated mesh).
    """
    remap, _ = weld_modulo_period(mesh, tol=tol)
    return np.asarray(remap, dtype=np.int64)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, twins: Optional[np.ndarray] = None) -> np.ndarray:
    """Area-weighted smooth vertex normals, (V,3) float32 unit.

    ``twins`` (from :func:`periodic_twins`) shares the sums between periodic
    copies of a vertex so normals are continuous across the tile border.
    Vertices used by no triangle get (0, 0, 1).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = face_cross(v, f)  # length = 2·area
    key = np.arange(len(v)) if twins is None else np.asarray(twins)
    acc = np.zeros((len(v), 3))
    for k in range(3):
        np.add.at(acc, key[f[:, k]], fn)
    acc = acc[key]
    norm = np.linalg.norm(acc, axis=1)
    out = np.where(norm[:, None] > 0, acc / np.where(norm > 0, norm, 1.0)[:, None], np.array([0.0, 0.0, 1.0]))
    return out.astype(np.float32)


def prepare_mesh(mesh: MeshTile, *, tol: float = DEFAULT_TOL) -> tuple[MeshTile, list]:
    """Check a mesh tile and make it ready for discretization.

    * triangles with repeated vertices or (near) zero area are dropped (a
      warning says how many);
    * missing normals are computed (area-weighted, shared across periodic
      twins), zero-length given normals are replaced the same way;
    * a periodic mesh must be one repeat: its x/y extent at most
      :data:`MAX_EXTENT_PERIODS` periods, and every open edge must have a
      twin open edge shifted by whole periods (the geometry continues in
      the neighbouring tile). Open edges away from the tile border (holes)
      only give a warning.

    Parameters
    ----------
    mesh : MeshTile
    tol : float
        Tolerance relative to the tile size (period, or extent of an
        isolated mesh) for welding twins and for degenerate areas.

    Returns
    -------
    mesh : MeshTile
        The prepared mesh (a new object; the input is not changed).
    warnings : list of str

    Raises
    ------
    InputError
        One line saying what is wrong.
    """
    if not isinstance(mesh, MeshTile):
        raise InputError(f"expected a MeshTile, got {type(mesh).__name__}")
    if mesh.n_faces == 0:
        raise InputError(f"mesh {mesh.name!r} has no triangles")
    warnings: list = []
    scale = tile_scale(mesh)
    atol = tol * scale
    v, f = mesh.vertices, mesh.faces
    area = face_areas(v, f)
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    degenerate = repeated | (area <= atol * atol)
    keep = ~degenerate
    if not keep.any():
        raise InputError(f"mesh {mesh.name!r}: all {mesh.n_faces} triangles are degenerate (zero area)")
    if degenerate.any():
        warnings.append(f"mesh {mesh.name!r}: dropped {int(degenerate.sum())} degenerate triangle(s) "
                        "(zero area or repeated vertices)")
    f = f[keep]
    used = np.unique(f)
    period = mesh.period
    twins = None
    if period is not None:
        lo = v[used].min(axis=0)
        hi = v[used].max(axis=0)
        for a, name in ((0, "x"), (1, "y")):
            span = (hi[a] - lo[a]) / period[a]
            if span > MAX_EXTENT_PERIODS + tol:
                raise InputError(
                    f"mesh {mesh.name!r} spans {span:.2f} periods in {name} ({hi[a] - lo[a]:.4g} for a period of "
                    f"{period[a]:.4g}); a periodic tile must be one repeat of the pattern"
                )
    kept = MeshTile(vertices=v, faces=f, period=period, name=mesh.name)
    twins = periodic_twins(kept, atol * 10)
    if period is not None:
        _check_border(v, f, twins, period, lo, hi, atol * 10, mesh.name, warnings)
    normals = mesh.normals
    if normals is None:
        normals = vertex_normals(v, f, twins)
    else:
        n = np.asarray(normals, dtype=np.float64)
        ln = np.linalg.norm(n, axis=1)
        bad = ln < 1e-6
        n = n / np.where(bad, 1.0, ln)[:, None]
        if bad[used].any():
            n[bad] = vertex_normals(v, f, twins)[bad]
            warnings.append(f"mesh {mesh.name!r}: replaced {int(bad[used].sum())} zero-length vertex normal(s)")
        normals = n.astype(np.float32)
    out = MeshTile(
        vertices=v, faces=f, period=period, face_material=mesh.face_material[keep], normals=normals,
        uv=None if mesh.uv is None else mesh.uv[keep], material_names=mesh.material_names, name=mesh.name,
    )
    return out, warnings


def _check_border(v, f, twins, period, lo, hi, atol, name, warnings) -> None:
    """Raise if an open edge at the tile border has no twin on the opposite side."""
    welded = twins[f]
    ok = (welded[:, 0] != welded[:, 1]) & (welded[:, 1] != welded[:, 2]) & (welded[:, 2] != welded[:, 0])
    unmatched = boundary_edges(welded[ok])
    if len(unmatched) == 0:
        return
    pa, pb = v[unmatched[:, 0]], v[unmatched[:, 1]]
    near = max(atol, 1e-3 * float(np.min(period)))
    for a, name_ax in ((0, "x"), (1, "y")):
        for side, other, sign in ((lo[a], hi[a], 1.0), (hi[a], lo[a], -1.0)):
            at = (np.abs(pa[:, a] - side) <= near) & (np.abs(pb[:, a] - side) <= near)
            if at.any():
                k = int(np.argmax(at))
                raise InputError(
                    f"mesh {name!r} is open at the tile border {name_ax}={side:.4g} (edge {np.round(pa[k], 4).tolist()}"
                    f"–{np.round(pb[k], 4).tolist()}), which does not match the opposite side "
                    f"{name_ax}={side + sign * period[a]:.4g} shifted by the period {period[a]:.4g}"
                )
    warnings.append(f"mesh {name!r} has {len(unmatched)} open edge(s) inside the tile (holes); "
                    "rays pass through them")


def edge_lengths(v, f):
    """(F,3) float64 length of edge k = (f[k], f[k+1]) of every triangle (vertices (V,3), faces (F,3))."""
    return np.stack([np.linalg.norm(v[f[:, (k + 1) % 3]] - v[f[:, k]], axis=1) for k in range(3)], axis=1)


def any_tangent(n: np.ndarray) -> np.ndarray:
    """(R,3) unit vectors orthogonal to unit normals n (Duff et al.)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    return np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)


def ray_lift(mesh: MeshTile, extra: float = np.inf) -> float:
    """How far ray origins leave the surface: 1e-3 of the median edge (and at most 1e-3 of ``extra``), scene units."""
    f = mesh.faces
    e = edge_lengths(mesh.vertices, f)
    return float(min(1e-3 * np.median(e), 1e-3 * extra))
