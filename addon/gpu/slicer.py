"""Drawing a volumetric texture over a mesh by slicing its prisms with view-orthogonal planes (thesis 10.3–10.5).

:class:`SlicedVolume` holds the prisms (``precompute.slicing.Prisms``, world
space), their texture and the volume texture; :meth:`SlicedVolume.draw`
draws all planes back to front into the bound framebuffer with one of the
three algorithms:

* ``SOFTWARE`` — the CPU slicer cuts every plane; the polygons are drawn;
* ``HYBRID`` — the CPU classifies, the vertex shader intersects the edges
  it names;
* ``HARDWARE`` — six fake vertices per prism, one instanced draw for all
  planes, every decision in the vertex shader (optionally with the
  bounding-sphere trivial reject there, as Table 10.1 measures it).

Blending is premultiplied "over", back to front, so semi-transparent volumes
come out right without sorting prisms.
"""

from __future__ import annotations

from dataclasses import dataclass

import gpu
import numpy as np
from gpu_extras.batch import batch_for_shader
from mathutils import Matrix

from ...precompute import slicing
from . import shaders, textures

__all__ = ["SlicedVolume", "DrawSettings", "fan_indices"]


@dataclass(frozen=True)
class DrawSettings:
    """How a sliced volume is drawn.

    Attributes
    ----------
    planes : int
        Planes of the stack (the thesis uses 250–1000).
    algorithm : str
        'SOFTWARE', 'HYBRID' or 'HARDWARE'.
    reject : bool
        Hardware algorithm: trivial reject by bounding sphere in the shader.
    shading : int
        0: the volume's colour and opacity as they are; 1: lit per pixel.
    light_direction : tuple of 3 float
        World direction toward the light (shading 1).
    ambient : float
        Share of light that does not depend on the direction (shading 1).
    opacity_scale : float
        Multiplies the volume's opacity.
    mipmaps : bool
        Read the volume's mip levels by the pixel's footprint (two mixed; knitwear too); off: level 0 only.
    """

    planes: int = 250
    algorithm: str = 'HARDWARE'
    reject: bool = True
    shading: int = 0
    light_direction: tuple = (0.3, 0.3, 0.9)
    ambient: float = 0.3
    opacity_scale: float = 1.0
    mipmaps: bool = True


def fan_indices(sizes: np.ndarray) -> np.ndarray:
    """Triangle-fan indices of consecutive polygons with ``sizes`` corners, shape (T, 3), int32."""
    sizes = np.asarray(sizes, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    tris = sizes - 2
    poly = np.repeat(np.arange(len(sizes)), tris)
    local = np.arange(int(tris.sum())) - np.repeat(np.concatenate([[0], np.cumsum(tris)[:-1]]), tris)
    first = starts[poly]
    return np.stack([first, first + local + 1, first + local + 2], axis=1).astype(np.int32)


def _uniform(program, name: str, value) -> None:
    """Set a push constant unless the compiler dropped it as unused (e.g. the plane in the software shader)."""
    try:
        program.uniform_from_name(name)
    except ValueError:
        return
    program.uniform_float(name, value)


class SlicedVolume:
    """A volume texture applied over prisms, ready to draw.

    Parameters
    ----------
    prisms : precompute.slicing.Prisms
        World-space prisms (from the garment's evaluated mesh).
    rgba : ndarray, shape (Z, Y, X, 4), float, or a sequence of them
        The volume: linear colour and opacity per voxel (straight alpha) — one array (its mip levels are
        built with ``precompute.slicing.mips.rgba_levels``) or its levels, level 0 first (e.g. a knit
        volume's own); at most ``shaders.MAX_LEVELS`` are uploaded.
    knit : KnitTextures, optional
        Instead of ``rgba``: the knitwear model's textures (all levels packed), with ``depth_voxels`` level 0's Z.
    """

    def __init__(self, prisms: slicing.Prisms, rgba=None, *, knit=None, depth_voxels: int = None):
        if (rgba is None) == (knit is None):
            raise ValueError("a sliced volume needs either RGBA voxels or knit textures")
        self.prisms = prisms
        self.knit = knit
        levels = ()
        if rgba is not None:
            levels = tuple(rgba) if isinstance(rgba, (tuple, list)) else \
                slicing.mips.rgba_levels(rgba, shaders.MAX_LEVELS)
            levels = levels[:shaders.MAX_LEVELS]
        #: The RGBA levels uploaded (level 0 first); empty for the knitwear model.
        self.levels = levels
        self.depth_voxels = int(levels[0].shape[0] if levels else depth_voxels)
        self.prism_texture = textures.prism_texture(prisms)
        self.level_textures = textures.volume_textures(levels)
        self._hardware_batch = None
        thickness = np.linalg.norm(prisms.top - prisms.base, axis=2).mean()
        #: Thickness of one voxel layer in world units: the opacity of a voxel is meant for this step.
        self.voxel_step = float(thickness) / self.depth_voxels

    @property
    def level_count(self) -> int:
        """Mip levels the fragment program can read: the RGBA levels uploaded, or the knit textures' packed ones."""
        return self.knit.levels if self.knit is not None else len(self.levels)

    @property
    def fragment(self) -> str:
        """The fragment program: 'KNIT' for the knitwear model, else 'VOLUME'."""
        return 'KNIT' if self.knit is not None else 'VOLUME'

    # -- batches -----------------------------------------------------------------------------------------
    def _hardware(self):
        if self._hardware_batch is None:
            p = len(self.prisms)
            vid = np.arange(6 * p, dtype=np.float32)
            fan = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]], dtype=np.int32)
            idx = (fan[None] + 6 * np.arange(p, dtype=np.int32)[:, None, None]).reshape(-1, 3)
            self._hardware_batch = batch_for_shader(shaders.program('HARDWARE', self.fragment), 'TRIS', {"vid": vid},
                                                     indices=idx)
        return self._hardware_batch

    def _software(self, stack):
        pos, uvw, prism, sizes = [], [], [], []
        for off in stack.offsets:
            poly = slicing.slice(self.prisms, stack.normal, off)
            pos.append(poly.points)
            uvw.append(poly.uvw)
            prism.append(np.repeat(poly.prism, poly.sizes))
            sizes.append(poly.sizes)
        return self._polygon_batch('SOFTWARE', self.fragment, sizes, {
            "position": np.concatenate(pos).astype(np.float32), "volume_coord": np.concatenate(uvw).astype(np.float32),
            "prism_id": np.concatenate(prism).astype(np.float32)})

    def _hybrid(self, stack):
        centre, radius = self.prisms.bounding_spheres()
        depth = centre @ stack.normal
        prism, edge, plane, sizes = [], [], [], []
        for i, off in enumerate(stack.offsets):
            near = np.nonzero(np.abs(depth - off) <= radius)[0]
            p, e, _, s, _ = slicing.slice_edges(self.prisms, stack.normal, off, near)
            prism.append(p)
            edge.append(e)
            plane.append(np.full(len(p), i))
            sizes.append(s)
        return self._polygon_batch('HYBRID', self.fragment, sizes, {
            "prism_id": np.concatenate(prism).astype(np.float32), "edge_id": np.concatenate(edge).astype(np.float32),
            "plane_index": np.concatenate(plane).astype(np.float32)})

    @staticmethod
    def _polygon_batch(algorithm, fragment, sizes, attributes):
        sizes = np.concatenate(sizes) if sizes else np.zeros(0, dtype=np.int64)
        if len(sizes) == 0:
            return None
        return batch_for_shader(shaders.program(algorithm, fragment), 'TRIS', attributes,
                                indices=fan_indices(sizes))

    # -- drawing -----------------------------------------------------------------------------------------
    def draw(self, view_projection: Matrix, view_direction, settings: DrawSettings, scene_depth=None) -> int:
        """Draw all planes back to front into the bound framebuffer.

        Parameters
        ----------
        view_projection : mathutils.Matrix
            World → clip space of the view.
        view_direction : sequence of 3 float
            Direction the view looks along (world); planes are orthogonal to it.
        settings : DrawSettings
        scene_depth : GPUTexture, optional
            Window-space depth of the scene the volume must hide behind (offscreen renders); in the viewport
            the framebuffer's own depth test does it.

        Returns
        -------
        int
            Number of planes drawn.
        """
        stack = slicing.view_planes(self.prisms, view_direction, int(settings.planes))
        program = shaders.program(settings.algorithm, self.fragment)
        if settings.algorithm == 'HARDWARE':
            batch = self._hardware()
        elif settings.algorithm == 'HYBRID':
            batch = self._hybrid(stack)
        else:
            batch = self._software(stack)
        if batch is None:
            return 0
        light = np.asarray(settings.light_direction, dtype=np.float64)
        light = light / max(np.linalg.norm(light), 1e-12)
        step_ratio = stack.spacing / self.voxel_step if self.voxel_step > 0 else 1.0
        program.bind()
        uniforms = {
            "view_projection": view_projection,
            "plane": (*stack.normal, 0.0),
            "stack": (float(stack.offsets[0]), stack.spacing, float(settings.reject),
                      float(self.level_count if settings.mipmaps else 1)),
            "shade": (float(settings.opacity_scale), float(step_ratio), float(settings.ambient),
                      float(settings.shading)),
            "light": (*light, 1.0 if scene_depth is not None else 0.0),
        }
        for name, value in uniforms.items():
            _uniform(program, name, value)
        program.uniform_sampler("prisms", self.prism_texture)
        if self.knit is not None:
            for name, tex in self.knit.samplers.items():
                program.uniform_sampler(name, tex)
        else:
            for k, name in enumerate(shaders.LEVEL_SAMPLERS):
                program.uniform_sampler(name, self.level_textures[min(k, len(self.level_textures) - 1)])
        if scene_depth is not None:
            program.uniform_sampler("scene_depth", scene_depth)
        gpu.state.blend_set('ALPHA_PREMULT')
        gpu.state.face_culling_set('NONE')
        gpu.state.depth_mask_set(False)
        try:
            if settings.algorithm == 'HARDWARE':
                batch.draw_instanced(program, instance_start=0, instance_count=len(stack.offsets))
            else:
                batch.draw(program)
        finally:
            gpu.state.blend_set('NONE')
        return len(stack.offsets)
