"""Blender lights on the CPU: direction and irradiance of a sun, point, spot or area light
(``docs/blender-light-units.md``), and the sRGB display transform of the renders."""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .sampling import unit

#: Irradiance per watt at unit distance on a surface facing a Blender light, as Cycles renders it
#: (measured with a white Diffuse BSDF, ``docs/blender-light-units.md``): point and spot lights
#: E = P/(4π d²) (radiant intensity P/(4π)), a small area light E = P·cos θ_e/(π d²) (a Lambertian
#: emitter, on-axis intensity P/π). A sun's strength is its irradiance (factor 1).
IRRADIANCE_PER_WATT = {"SUN": 1.0, "POINT": 1.0 / (4.0 * np.pi), "SPOT": 1.0 / (4.0 * np.pi), "AREA": 1.0 / np.pi}
LIGHT_KINDS = tuple(IRRADIANCE_PER_WATT)


def local_light(kind: str, power: float, color, position, axis, points, *, spot_size: float = np.pi,
                spot_blend: float = 0.0):
    """Direction toward a Blender light and its irradiance on a surface facing it, at world ``points``.

    Parameters
    ----------
    kind : {'SUN', 'POINT', 'SPOT', 'AREA'}
    power : float
        The light's ``energy`` (W, or W/m² = the irradiance for a sun).
    color : (3,) RGB
    position : (3,) world position of the light (ignored for a sun)
    axis : (3,) the light's world Z axis (a sun: toward the sun; spot and area lights emit along −Z)
    points : (...,3) world positions of the shading points
    spot_size, spot_blend : float
        Blender's spot cone (full angle, radians) and blend.

    Returns
    -------
    l : (...,3) float64
        Unit vectors toward the light.
    e : (...,3) float64
        Irradiance E (RGB) without the receiver's cosine: ``colour · P · k / d²`` with
        :data:`IRRADIANCE_PER_WATT` k, times (spot) the cone
        ``smoothstep((cos θ − cos(size/2)) / ((1 − cos(size/2))·blend))`` and (area)
        ``max(cos θ_e, 0)``; θ the angle from the light's −Z axis. The radius of point and spot
        lights and the size of area lights are not modelled (exact for radius 0 and small areas;
        Cycles' soft falloff of a point light of radius r gives about d²/(d² + r²) of this).
        The key-light mode of the node groups evaluates the same (``addon/nodes_common.key_light_terms``).
    """
    kind = str(kind).upper()
    if kind not in IRRADIANCE_PER_WATT:
        raise InputError(f"light kind must be one of {LIGHT_KINDS}, got {kind!r}")
    pts = np.asarray(points, dtype=np.float64)
    col = np.asarray(color, dtype=np.float64) * float(power) * IRRADIANCE_PER_WATT[kind]
    z = unit(axis)
    if kind == "SUN":
        return np.broadcast_to(z, pts.shape).copy(), np.broadcast_to(col, pts.shape).copy()
    to = np.asarray(position, dtype=np.float64) - pts
    d2 = np.maximum(np.sum(to * to, axis=-1), 1e-8)
    l = to / np.sqrt(d2)[..., None]
    cos_e = l @ z
    fall = 1.0 / d2
    if kind == "SPOT":
        ch = np.cos(0.5 * float(spot_size))
        t = np.clip((cos_e - ch) / max((1.0 - ch) * float(spot_blend), 1e-6), 0.0, 1.0)
        fall = fall * t * t * (3.0 - 2.0 * t)
    elif kind == "AREA":
        fall = fall * np.maximum(cos_e, 0.0)
    return l, fall[..., None] * col



def to_srgb(linear) -> np.ndarray:
    """Linear Rec.709 → sRGB-encoded values in [0, 1] (Blender's "Standard" view transform)."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)

