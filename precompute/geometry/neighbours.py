"""Near pairs of yarn nodes in a periodic tile, periodic images included (contact and clearance).

The yarns of a tile are sampled as nodes: point ``k`` lies on yarn
``yarn[k]`` at arc length ``arc[k]``; a periodic yarn continues as its
nodes shifted by ``shift[yarn]`` (a whole number of periods), one period
being ``length[yarn]`` long. :func:`near_pairs` finds every pair of nodes
closer than a cutoff, each physical pair once:

* a pair is ``(i, j, o)``: node ``i`` of the base period and node ``j``
  shifted by the image offset ``o = (m px, n py, 0)``; of ``(i, j, o)`` and
  its periodic translate ``(j, i, -o)`` only the one with ``o`` after 0 in
  lexicographic order (or ``o = 0`` and ``i < j``) is kept;
* nodes of the same yarn whose image is the yarn itself continued
  (``o = q · shift``) are neighbours along the tube, not a contact, when
  they are less than ``exclude[i]`` apart along it (arc distance
  ``|arc[i] - arc[j] - q · length|``).

Search: the images near the base nodes are sorted into cells of side
``cutoff`` in x and y; each base node takes the 3 × 3 cells around its own
(binary search on the sorted cell keys), then the full distance is tested —
no Python loop over points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["NodeSet", "near_pairs"]


@dataclass(frozen=True, eq=False)
class NodeSet:
    """Which yarn each node lies on and where (the topology :func:`near_pairs` needs).

    Attributes
    ----------
    yarn : (N,) int64
        Yarn index of each node (0 .. Y-1).
    arc : (N,) float64
        Arc length of each node along its yarn, from the yarn's first node.
    length : (Y,) float64
        Length of one period of each yarn (inf for an open yarn).
    shift : (Y,3) float64
        Periodic continuation of each yarn (zeros for an open one).
    period : (2,) float64
        ``(px, py)``.
    """

    yarn: np.ndarray
    arc: np.ndarray
    length: np.ndarray
    shift: np.ndarray
    period: np.ndarray


def _offsets(points: np.ndarray, period: np.ndarray, cutoff: float) -> np.ndarray:
    """Image offsets ``(O,3)`` that can bring any node within ``cutoff`` of another."""
    reach = np.ptp(points[:, :2], axis=0) + cutoff
    ni, nj = (int(math.ceil(reach[k] / period[k])) for k in range(2))
    m, n = np.meshgrid(np.arange(-ni, ni + 1), np.arange(-nj, nj + 1), indexing="ij")
    off = np.zeros((m.size, 3))
    off[:, 0] = m.reshape(-1) * period[0]
    off[:, 1] = n.reshape(-1) * period[1]
    return off


def _same_copy(nodes: NodeSet, yi, off):
    """For pairs on the same yarn ``yi``: how many shifts ``off`` is (float), NaN when it is another copy."""
    sh = nodes.shift[yi]
    n2 = np.sum(sh[:, :2] ** 2, axis=1)
    q = np.where(n2 > 0, np.sum(off[:, :2] * sh[:, :2], axis=1) / np.maximum(n2, 1e-300), np.nan)
    qr = np.round(q)
    exact = np.linalg.norm(off[:, :2] - qr[:, None] * sh[:, :2], axis=1) <= 1e-9 * float(np.max(nodes.period))
    return np.where(exact & (n2 > 0) | (np.linalg.norm(off[:, :2], axis=1) == 0), np.nan_to_num(qr), np.nan)


def near_pairs(points, nodes: NodeSet, cutoff: float, exclude) -> tuple:
    """Every node pair closer than ``cutoff`` in the periodic tile (see the module notes).

    Parameters
    ----------
    points : (N,3) float64
        Node positions (unwrapped: a yarn's nodes follow each other).
    nodes : NodeSet
    cutoff : float
        Largest centre distance of a pair.
    exclude : float or (N,) array_like of float
        Arc distance below which two nodes of the same yarn copy are not a pair.

    Returns
    -------
    i, j : (K,) int64
        Node indices.
    offset : (K,3) float64
        Image offset of node ``j`` (the pair is ``points[i]`` and ``points[j] + offset``).
    """
    p = np.asarray(points, dtype=np.float64)
    N = len(p)
    excl = np.broadcast_to(np.asarray(exclude, dtype=np.float64), (N,))
    offs = _offsets(p, nodes.period, cutoff)
    O = len(offs)
    q = (p[None] + offs[:, None]).reshape(-1, 3)  # image o of node j at o * N + j
    lo_box, hi_box = p.min(axis=0) - cutoff, p.max(axis=0) + cutoff
    inside = np.flatnonzero(np.all((q >= lo_box) & (q <= hi_box), axis=1))  # images that can reach a node
    # Cells of side `cutoff` in x and y: a pair lies in the same or a neighbouring cell.
    cx = np.floor((q[inside, :2] - lo_box[:2]) / cutoff).astype(np.int64)
    ny = int(cx[:, 1].max()) + 3 if len(cx) else 3
    key = (cx[:, 0] + 1) * ny + (cx[:, 1] + 1)
    order = np.argsort(key, kind="stable")
    keys = key[order]
    order = inside[order]
    pc = np.floor((p[:, :2] - lo_box[:2]) / cutoff).astype(np.int64) + 1
    los, his = [], []
    for dx in (-1, 0, 1):
        base = (pc[:, 0] + dx) * ny + pc[:, 1]
        # The three cells (dx, -1..1) are consecutive keys.
        los.append(np.searchsorted(keys, base - 1, side="left"))
        his.append(np.searchsorted(keys, base + 1, side="right"))
    lo, hi = np.stack(los, 1).reshape(-1), np.stack(his, 1).reshape(-1)
    cnt = hi - lo
    i = np.repeat(np.repeat(np.arange(N), 3), cnt)
    k = order[np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(lo, cnt)]
    oi, j = k // N, k % N
    d = q[k] - p[i]
    ok = np.einsum("ij,ij->i", d, d) < cutoff * cutoff
    i, j, oi = i[ok], j[ok], oi[ok]
    off = offs[oi]
    # One of each periodic translate: o > 0 lexicographically, or o == 0 and i < j.
    ox, oy = off[:, 0], off[:, 1]
    keep = (ox > 0) | ((ox == 0) & (oy > 0)) | ((ox == 0) & (oy == 0) & (i < j))
    i, j, off = i[keep], j[keep], off[keep]
    same = nodes.yarn[i] == nodes.yarn[j]
    if np.any(same):
        s = np.flatnonzero(same)
        turns = _same_copy(nodes, nodes.yarn[i[s]], off[s])
        along = np.where(turns == 0, 0.0, np.nan_to_num(turns) * nodes.length[nodes.yarn[i[s]]])
        gap = np.abs(nodes.arc[i[s]] - nodes.arc[j[s]] - along)
        near = np.isfinite(turns) & (gap < excl[i[s]])
        drop = np.zeros(len(i), bool)
        drop[s[near]] = True
        i, j, off = i[~drop], j[~drop], off[~drop]
    return i.astype(np.int64), j.astype(np.int64), off
