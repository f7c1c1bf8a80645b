"""Yarn curves ↔ the node system the relaxation works on.

Each periodic yarn of a tile is sampled as ``m`` nodes per Bézier segment of
its skeleton, at equal arc length inside the segment, so the skeleton's
segment ends (a weave's crossings, a knit's knots) are nodes. A yarn's last
node is followed by its first shifted by the yarn's ``shift``: the node
positions of one period are the unknowns and periodicity holds by
construction. Back to curves, every node interval becomes one cubic
Bézier segment of a C1 Catmull-Rom curve through the nodes
(:func:`~precompute.geometry.bezier.polyline_curve`), with the material of
the skeleton segment it came from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ...core.errors import InputError
from ..bezier import bezier_eval, polyline_curve
from ..neighbours import NodeSet
from ..sections import YarnSection

__all__ = ["YarnSystem", "discretize", "to_curves"]

_DENSE = 64  # dense samples per Bézier segment for arc length


@dataclass(frozen=True, eq=False)
class YarnSystem:
    """Nodes of all yarns and their topology.

    Attributes
    ----------
    points : (N,3) float64
        Node positions of the skeleton.
    nodes : NodeSet
        Yarn, arc length (of the skeleton), period length and shift per node/yarn.
    start : (Y+1,) int64
        Nodes of yarn k are ``start[k] .. start[k+1]-1``.
    nxt, prv : (N,) int64
        Next and previous node along the yarn (cyclic within a yarn).
    wrap_next : (N,3) float64
        Added to ``points[nxt]`` for the edge leaving node i (the yarn's
        shift at its last node, else 0); ``wrap_prev`` likewise for the
        edge arriving at node i (minus the shift at its first node).
    wrap_prev : (N,3) float64
    per_segment : int
        Nodes per skeleton segment (m).
    radius : (Y,) float64
        Equivalent yarn radii.
    curves : tuple of YarnCurve
        The skeleton.
    """

    points: np.ndarray
    nodes: NodeSet
    start: np.ndarray
    nxt: np.ndarray
    prv: np.ndarray
    wrap_next: np.ndarray
    wrap_prev: np.ndarray
    per_segment: int
    radius: np.ndarray
    curves: tuple

    @property
    def n_nodes(self) -> int:
        return len(self.points)

    def node_yarn(self) -> np.ndarray:
        """(N,) yarn index of each node."""
        return self.nodes.yarn

    def edge_lengths(self, points) -> np.ndarray:
        """(N,) length of the edge leaving each node."""
        return np.linalg.norm(points[self.nxt] + self.wrap_next - points, axis=1)

    def yarn_lengths(self, points) -> np.ndarray:
        """(Y,) polyline length of one period of each yarn."""
        return np.bincount(self.nodes.yarn, self.edge_lengths(points), minlength=len(self.curves))


def _segment_nodes(control: np.ndarray, m: int) -> np.ndarray:
    """``(S·m, 3)`` points at equal arc length inside each Bézier segment (segment starts included)."""
    dense, _ = bezier_eval(control, np.linspace(0.0, 1.0, _DENSE + 1))  # (S, D+1, 3)
    step = np.linalg.norm(np.diff(dense, axis=1), axis=2)
    cum = np.concatenate([np.zeros((len(control), 1)), np.cumsum(step, axis=1)], axis=1)  # (S, D+1)
    want = cum[:, -1:] * (np.arange(m) / m)[None]  # (S, m)
    # Interpolate each segment's dense polyline at the wanted arc lengths (vectorised over segments).
    idx = np.clip(np.sum(cum[:, None, :] <= want[:, :, None], axis=2) - 1, 0, _DENSE - 1)
    s = np.arange(len(control))[:, None]
    c0, c1 = cum[s, idx], cum[s, idx + 1]
    f = np.where(c1 > c0, (want - c0) / np.maximum(c1 - c0, 1e-300), 0.0)[..., None]
    return (dense[s, idx] * (1 - f) + dense[s, idx + 1] * f).reshape(-1, 3)


def discretize(curves, period, spacing: float) -> YarnSystem:
    """Nodes of the periodic yarns ``curves``, at most about ``spacing`` apart.

    Parameters
    ----------
    curves : sequence of YarnCurve
        Periodic skeleton curves (``shift`` set).
    period : (2,) float
    spacing : float
        Largest wanted node spacing (scene units).

    Returns
    -------
    YarnSystem
    """
    curves = tuple(curves)
    if any(c.shift is None for c in curves):
        raise InputError("relax: every yarn must be periodic (open yarns cannot be relaxed)")
    seg_len = max(float(np.max(np.linalg.norm(np.diff(c.control, axis=1), axis=2).sum(axis=1))) for c in curves)
    m = max(2, int(math.ceil(seg_len / spacing)))
    pts, yarn, start = [], [], [0]
    for k, c in enumerate(curves):
        p = _segment_nodes(c.control, m)
        pts.append(p)
        yarn.append(np.full(len(p), k))
        start.append(start[-1] + len(p))
    points = np.concatenate(pts)
    yarn = np.concatenate(yarn).astype(np.int64)
    start = np.array(start, dtype=np.int64)
    N = len(points)
    idx = np.arange(N)
    first, last = start[yarn], start[yarn + 1] - 1
    nxt = np.where(idx == last, first, idx + 1)
    prv = np.where(idx == first, last, idx - 1)
    shift = np.stack([np.asarray(c.shift, dtype=np.float64) for c in curves])
    wrap_next = np.where((idx == last)[:, None], shift[yarn], 0.0)
    wrap_prev = np.where((idx == first)[:, None], -shift[yarn], 0.0)
    edge = np.linalg.norm(points[nxt] + wrap_next - points, axis=1)
    arc = np.zeros(N)
    for k in range(len(curves)):
        e = edge[start[k]:start[k + 1]]
        arc[start[k]:start[k + 1]] = np.concatenate([[0.0], np.cumsum(e)[:-1]])
    length = np.bincount(yarn, edge, minlength=len(curves))
    nodes = NodeSet(yarn, arc, length, shift, np.asarray(period, dtype=np.float64))
    radius = np.array([c.radius for c in curves])
    return YarnSystem(points, nodes, start, nxt, prv, wrap_next, wrap_prev, m, radius, curves)


def to_curves(system: YarnSystem, points, sections) -> tuple:
    """The relaxed yarns as Bézier curves through the nodes.

    Parameters
    ----------
    system : YarnSystem
    points : (N,3) float64
        Node positions.
    sections : sequence of YarnSection or None
        One per yarn.

    Returns
    -------
    tuple of YarnCurve
        ``m`` segments per skeleton segment; segment ``k`` has the material
        of skeleton segment ``k // m``; same radius, yarn id and shift.
    """
    out = []
    for k, c in enumerate(system.curves):
        p = points[system.start[k]:system.start[k + 1]]
        mats = np.repeat(c.materials, system.per_segment)
        sec = sections[k]
        if sec is not None and not isinstance(sec, YarnSection):
            raise InputError(f"relax: section of yarn {c.yarn} must be a YarnSection or None")
        curve = polyline_curve(p, c.radius, c.yarn, mats, c.shift, smooth=True)
        out.append(replace(curve, section=sec))
    return tuple(out)
