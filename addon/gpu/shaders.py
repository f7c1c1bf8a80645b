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

__all__ = ["ALGORITHMS", "FRAGMENTS", "MAX_LEVELS", "LEVEL_SAMPLERS", "SOURCE_DIR", "program", "free", "ShaderError"]

#: shaders/ at the root of the extension package.
SOURCE_DIR = Path(__file__).resolve().parents[2] / "shaders" / "slicing"

#: Algorithm → (vertex source, vertex inputs as (type, name)).
ALGORITHMS = {
    'SOFTWARE': ("software.vert.glsl", (('VEC3', 'position'), ('VEC3', 'volume_coord'), ('FLOAT', 'prism_id'))),
    'HYBRID': ("hybrid.vert.glsl", (('FLOAT', 'prism_id'), ('FLOAT', 'edge_id'), ('FLOAT', 'plane_index'))),
    'HARDWARE': ("hardware.vert.glsl", (('FLOAT', 'vid'),)),
}

#: Mip levels the volume fragment program takes (samplers volume_0 … volume_7; keep equal to volume.frag.glsl).
MAX_LEVELS = 8
#: Sampler names of the volume's levels.
LEVEL_SAMPLERS = tuple(f"volume_{k}" for k in range(MAX_LEVELS))

#: Fragment programs → (source, samplers after the shared ones).
FRAGMENTS = {
    'VOLUME': ("volume.frag.glsl", LEVEL_SAMPLERS),
    'KNIT': ("knit.frag.glsl", ("knit_a", "knit_b", "knit_c", "knit_shadow", "knit_params", "knit_chart")),
}
#: The 3D samplers (the others are 2D).
SAMPLERS_3D = {"knit_a", "knit_b", "knit_c", "knit_shadow", *LEVEL_SAMPLERS}

_cache: dict = {}


class ShaderError(RuntimeError):
    """A slicing shader could not be built on this GPU backend."""


def _source(name: str) -> str:
    return (SOURCE_DIR / name).read_text(encoding="utf-8")


def _create_info(algorithm: str, fragment: str):
    vert_name, inputs = ALGORITHMS[algorithm]
    frag_name, samplers = FRAGMENTS[fragment]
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
    info.push_constant('VEC4', "stack")   # first offset, step, trivial reject, mip levels read (1: level 0 only)
    info.push_constant('VEC4', "shade")   # opacity scale, step ratio, ambient, shading mode
    info.push_constant('VEC4', "light")   # xyz direction toward the light, w: test against the scene depth
    info.sampler(0, 'FLOAT_2D', "prisms")
    info.sampler(1, 'FLOAT_2D', "scene_depth")
    for slot, name in enumerate(samplers, start=2):
        info.sampler(slot, 'FLOAT_3D' if name in SAMPLERS_3D else 'FLOAT_2D', name)
    info.fragment_out(0, 'VEC4', "color")
    info.vertex_source(_source("prism_fetch.glsl") + "\n" + _source(vert_name))
    info.fragment_source(_source(frag_name))
    return info


def program(algorithm: str, fragment: str = 'VOLUME'):
    """The compiled program of an algorithm ('SOFTWARE', 'HYBRID', 'HARDWARE') and a fragment stage
    ('VOLUME': colour and opacity, optionally lit; 'KNIT': the knitwear model), built on first use."""
    if algorithm not in ALGORITHMS:
        raise ShaderError(f"unknown slicing algorithm {algorithm!r} (choose from {', '.join(ALGORITHMS)})")
    if fragment not in FRAGMENTS:
        raise ShaderError(f"unknown slice shading {fragment!r} (choose from {', '.join(FRAGMENTS)})")
    key = (algorithm, fragment)
    if key not in _cache:
        try:
            _cache[key] = gpu.shader.create_from_info(_create_info(algorithm, fragment))
        except Exception as e:  # the GPU module raises plain Exceptions with the compiler log
            first = next((line.strip() for line in str(e).splitlines() if line.strip()), "no compiler message")
            raise ShaderError(f"the {algorithm.lower()} slicing shader does not compile on the "
                              f"{gpu.platform.backend_type_get()} backend: {first}") from e
    return _cache[key]


def free() -> None:
    """Forget the compiled programs (unregister, or a GPU context that went away)."""
    _cache.clear()
