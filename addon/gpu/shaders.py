"""The slicing shaders, created lazily from ``shaders/slicing/`` through ``GPUShaderCreateInfo``.

Blender 5 creates Python shaders only from create-infos (``GPUShader(vert,
frag)`` is gone, and direct creation fails on Vulkan), so every program is
described here: its vertex inputs, the interface to the fragment stage,
samplers and push constants — packed into four ``vec4`` after the matrix so
that they fit the 128 bytes Vulkan guarantees.  Nothing is compiled at
import or register time; :func:`free` drops the cache on unregister.
"""

from __future__ import annotations

from pathlib import Path

import gpu

__all__ = ["ALGORITHMS", "SOURCE_DIR", "program", "free", "ShaderError"]

#: shaders/ at the root of the extension package.
SOURCE_DIR = Path(__file__).resolve().parents[2] / "shaders" / "slicing"

#: Algorithm → (vertex source, vertex inputs as (type, name)).
ALGORITHMS = {
    'SOFTWARE': ("software.vert.glsl", (('VEC3', 'position'), ('VEC3', 'volume_coord'), ('FLOAT', 'prism_id'))),
    'HYBRID': ("hybrid.vert.glsl", (('FLOAT', 'prism_id'), ('FLOAT', 'edge_id'), ('FLOAT', 'plane_index'))),
    'HARDWARE': ("hardware.vert.glsl", (('FLOAT', 'vid'),)),
}

_cache: dict = {}


class ShaderError(RuntimeError):
    """A slicing shader could not be built on this GPU backend."""


def _source(name: str) -> str:
    return (SOURCE_DIR / name).read_text(encoding="utf-8")


def _create_info(algorithm: str):
    vert_name, inputs = ALGORITHMS[algorithm]
    info = gpu.types.GPUShaderCreateInfo()
    for slot, (kind, name) in enumerate(inputs):
        info.vertex_in(slot, kind, name)
    iface = gpu.types.GPUStageInterfaceInfo(f"loomlight_slice_{algorithm.lower()}")
    iface.smooth('VEC3', "uvw")
    iface.flat('VEC3', "frame_t")
    iface.flat('VEC3', "frame_b")
    iface.flat('VEC3', "frame_n")
    info.vertex_out(iface)
    info.push_constant('MAT4', "view_projection")
    info.push_constant('VEC4', "plane")   # xyz normal (unit, toward the viewer), w offset
    info.push_constant('VEC4', "stack")   # first offset, step, trivial reject, volume depth (voxels)
    info.push_constant('VEC4', "shade")   # opacity scale, step ratio, ambient, shading mode
    info.push_constant('VEC4', "light")   # xyz direction toward the light, w: test against the scene depth
    info.sampler(0, 'FLOAT_2D', "prisms")
    info.sampler(1, 'FLOAT_3D', "volume")
    info.sampler(2, 'FLOAT_2D', "scene_depth")
    info.fragment_out(0, 'VEC4', "color")
    info.vertex_source(_source("prism_fetch.glsl") + "\n" + _source(vert_name))
    info.fragment_source(_source("volume.frag.glsl"))
    return info


def program(algorithm: str):
    """The compiled program of one algorithm ('SOFTWARE', 'HYBRID' or 'HARDWARE'), built on first use."""
    if algorithm not in ALGORITHMS:
        raise ShaderError(f"unknown slicing algorithm {algorithm!r} (choose from {', '.join(ALGORITHMS)})")
    if algorithm not in _cache:
        try:
            _cache[algorithm] = gpu.shader.create_from_info(_create_info(algorithm))
        except Exception as e:  # the GPU module raises plain Exceptions with the compiler log
            first = next((line.strip() for line in str(e).splitlines() if line.strip()), "no compiler message")
            raise ShaderError(f"the {algorithm.lower()} slicing shader does not compile on the "
                              f"{gpu.platform.backend_type_get()} backend: {first}") from e
    return _cache[algorithm]


def free() -> None:
    """Forget the compiled programs (unregister, or a GPU context that went away)."""
    _cache.clear()
