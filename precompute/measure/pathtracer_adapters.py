"""Scene adapters of the reference path tracer: heightfields and mesh surfaces.

Each adapter gives :func:`precompute.measure.pathtracer.render` its start
samples, traces rays through its periodic scene and shades the hits:

* :class:`HeightfieldPaths` — start at the texels (lifted texel centres),
  shade with the bilinearly interpolated normal and the material of the
  nearest texel at the true hit point;
* :class:`MeshPaths` — start at the samples of a
  :class:`~precompute.surfaces.Surface`, shade with the normal interpolated
  from the mesh's vertex normals with the hit's barycentrics and the
  material of the triangle hit. Nothing is discretized except the start
  points; no visibility table is shared with the transport.
"""

from __future__ import annotations

import numpy as np

from ..core import microbrdf
from ..core.errors import InputError
from ..core.microbrdf import MicroBRDF
from ..core.raycast import RayHits
from ..core.texels import nearest_texel, sample_bilinear
from ..core.vectors import face_normals, normalized_or
from ..surfaces import Surface
from ..visibility import ORIGIN_LIFT, heightfield_normals, heightfield_scene, ray_origins, validate_heightfield
from ..visibility.scenes import MAX_REENTRIES, mesh_scene


class HeightfieldPaths:
    """A heightfield tile for the path tracer; samples are its texels.

    Parameters
    ----------
    height : (H,W) float
    extent : (2,) float
    brdf : MicroBRDF
        Per-texel micro BRDF of shape (H, W).
    periodic : bool
    """

    def __init__(self, height, extent, brdf: MicroBRDF, *, periodic: bool = True):
        h, e = validate_heightfield(height, extent)
        if brdf.shape != h.shape:
            raise InputError("micro BRDF and heightfield must have the same resolution")
        self.shape = h.shape
        self.extent = e
        self.periodic = bool(periodic)
        self.scene = heightfield_scene(h, e, periodic)
        self.normals = heightfield_normals(h, e, periodic)
        self.origins = ray_origins(h, e, self.normals).reshape(-1, 3)
        self.brdf = brdf.flat()
        rows, cols = h.shape
        self.lift = ORIGIN_LIFT * min(e[0] / cols, e[1] / rows)

    def default_samples(self) -> np.ndarray:
        """(H·W,) int64: every texel."""
        return np.arange(int(np.prod(self.shape)))

    def start(self, samples: np.ndarray) -> tuple:
        """Lifted texel centres (R,3), texel normals (R,3) and micro BRDF of flat texel indices."""
        return self.origins[samples], self.normals.reshape(-1, 3)[samples], self.brdf.take(samples)

    def trace(self, origins: np.ndarray, directions: np.ndarray) -> RayHits:
        """Rays through the periodic heightfield scene."""
        return self.scene.trace(origins, directions)

    def shade(self, hits: RayHits) -> tuple:
        """Bilinear unit normals and nearest-texel micro BRDF at the hits."""
        rows, cols = self.shape
        uv = hits.position[hits.hit][:, :2] / self.extent
        nrm = sample_bilinear(self.normals, uv, self.periodic)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        return nrm, self.brdf.take(nearest_texel(uv, rows, cols, self.periodic))


def material_brdf(materials) -> MicroBRDF:
    """One flat MicroBRDF entry per material id.

    Parameters
    ----------
    materials : MicroBRDF or sequence of (albedo, specular, exponent, lobe)
        As for :func:`precompute.core.microbrdf.from_materials`.

    Returns
    -------
    MicroBRDF
        (n_materials,) parameters.
    """
    if isinstance(materials, MicroBRDF):
        return materials.flat()
    mats = list(materials)
    return microbrdf.from_materials(np.arange(len(mats)), mats)


class MeshPaths:
    """The samples of a mesh surface for the path tracer.

    Parameters
    ----------
    surface : Surface
        Start points (sample positions, normals and materials) and the mesh.
    materials : sequence of (albedo, specular, exponent, lobe) or MicroBRDF
        Micro BRDF per material id (:func:`material_brdf`).
    max_reentries : int
        Periodic re-entries of a ray before it counts as lost.
    """

    def __init__(self, surface: Surface, materials, *, max_reentries: int = MAX_REENTRIES):
        self.surface = surface
        self.mats = material_brdf(materials)
        self.mesh = surface.mesh
        if int(self.mesh.face_material.max()) >= len(self.mats.specular):
            raise InputError(f"the mesh uses material ids up to {int(self.mesh.face_material.max())} "
                             f"but {len(self.mats.specular)} material(s) are given")
        self.shape = tuple(surface.shape)
        self.lift = surface.lift
        self.max_reentries = int(max_reentries)
        self.scene = mesh_scene(self.mesh)
        self.vertex_normals = self.mesh.normals.astype(np.float64)

    def default_samples(self) -> np.ndarray:
        """(R,) int64: every valid surface sample."""
        return np.flatnonzero(self.surface.valid)

    def start(self, samples: np.ndarray) -> tuple:
        """Sample positions lifted along their unit normals, the normals, and the samples' micro BRDF."""
        s = self.surface
        nrm = s.normals[samples].astype(np.float64)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        origin = s.positions[samples].astype(np.float64) + self.lift * nrm
        return origin, nrm, self.mats.take(s.material[samples])

    def trace(self, origins: np.ndarray, directions: np.ndarray) -> RayHits:
        """Rays through the periodic mesh scene."""
        return self.scene.trace(origins, directions, max_reentries=self.max_reentries)

    def shade(self, hits: RayHits) -> tuple:
        """Interpolated unit normals and the micro BRDF of the triangles at the hits."""
        face, bary = hits.face[hits.hit], hits.barycentric[hits.hit]
        fc = self.mesh.faces[face]
        w = np.stack([1 - bary[:, 0] - bary[:, 1], bary[:, 0], bary[:, 1]], 1)
        n = np.einsum("rk,rkc->rc", w, self.vertex_normals[fc])
        n = normalized_or(n, face_normals(self.mesh.vertices, fc))
        return n, self.mats.take(self.mesh.face_material[face])
