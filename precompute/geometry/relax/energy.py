"""The yarn-level energy of a periodic tile and its gradient (Kaldor et al. 2008, without twist).

With node positions ``x`` (:class:`~.model.YarnSystem`), edges ``e_i = x_{i+1} - x_i``
(the yarn's shift added over its closing edge), unit edges ``ê_i`` and
``c_i = ê_{i-1} · ê_i``::

    E = Σ_edges  ½ k_i ℓ_i (|e_i| / ℓ_i - 1)²                   stretching (near inextensible)
      + Σ_nodes  B_i · 2 (1 - c_i) / λ_i                       bending (≈ B ∫ κ² ds)
      + Σ_pairs  κ · b(g_p)                                    contact between yarns
      + Σ_nodes  T λ_i (e_i - 1)² / (2 f)                       transverse compression (flattening)
      + Σ_edges  G (e_{i+1} - e_i)² / (2 ℓ_i)                   width variation along the yarn
      + Σ_nodes  ½ P_i λ_i z_i²                                  pressing towards the mid-plane z = 0

* ``ℓ_i`` is the rest length: the skeleton's edge shortened by the
  pre-strain ε_T, so a yarn pulls with tension ``T = k ε_T`` — the balance of
  warp and weft tension decides which yarn straightens and which crimps;
* ``λ_i`` is the skeleton's Voronoi length at node i (half of both edges),
  ``2 (1 - cos φ) / λ ≈ κ² λ`` for the turning angle φ = κ λ;
* a contact pair p of nodes i, j (j possibly in a periodic image) has the
  gap ``g = |D| - h_i - h_j`` for ``D = x_j + o - x_i``; ``h`` is the support
  function of the node's flattened section along ``D`` — the section lies in
  the plane normal to the node's chord ``x_{i+1} - x_{i-1}``, its width
  horizontal (:func:`~precompute.geometry.sections.oriented_support`) — so a
  positive gap separates the two sections (separating axis ``D``);
* ``b(g) = -(g - ĝ)² ln(g / ĝ)`` for ``0 < g < ĝ`` and 0 beyond (the barrier
  of incremental potential contact, C² at ĝ, infinite at contact): the
  energy is infinite for touching or interpenetrating yarns, so a minimiser
  that only accepts finite energies never lets yarns pass into each other.

* the section aspect ratio ``e_i`` at every node is an unknown too (the
  half-axes follow from it at constant area,
  :func:`~precompute.geometry.sections.unit_half_axes`): the contact forces
  flatten a yarn and its transverse stiffness ``T / (f r)`` (f the
  ``flattening`` compliance) resists, so at equilibrium
  ``e = 1 + f q r / T`` for the contact force q per unit length; widening is
  bounded by the lateral contacts (jamming). The fibres cannot change their
  arrangement abruptly along the yarn: ``G = section_smoothing · T r²``
  penalises ``∫ (de/ds)² ds``, so a yarn pressed flat at its crossings
  stays wide between them and narrows only where a crossing yarn passes
  between it and its neighbour.

Everything is vectorised over edges, nodes and pairs (``np.bincount`` for
the scatter), no Python loop over points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sections import oriented_support, unit_half_axes
from .model import YarnSystem

__all__ = ["EnergyModel", "Evaluation"]


@dataclass(frozen=True, eq=False)
class Evaluation:
    """One energy evaluation.

    Attributes
    ----------
    energy : float
        Total (inf where yarns touch or interpenetrate).
    gradient : (N,3) float64 or None
        dE/dx (None when the energy is infinite).
    gradient_aspect : (N,) float64 or None
        dE/de of the nodes' aspect ratios.
    parts : dict of str to float
        ``stretch``, ``bend``, ``contact``, ``flatten``.
    force : (N,) float64 or None
        Magnitude of the contact force on each node (summed over its pairs).
    min_gap : float
        Smallest gap of the pairs (inf without pairs).
    """

    energy: float
    gradient: object
    gradient_aspect: object
    parts: dict
    force: object
    min_gap: float


def _scatter(index, values, n):
    """``(n,3)`` sums of ``values (K,3)`` by ``index (K,)``."""
    return np.stack([np.bincount(index, values[:, k], minlength=n) for k in range(3)], axis=1)


@dataclass(frozen=True, eq=False)
class EnergyModel:
    """Stiffnesses and rest state of the energy (see the module notes).

    Attributes
    ----------
    system : YarnSystem
    rest : (N,) float64
        Rest length of the edge leaving each node.
    k_stretch : (N,) float64
        Stretching stiffness (force) of each edge.
    bend : (N,) float64
        Bending stiffness B at each node (force × length²).
    voronoi : (N,) float64
        Skeleton Voronoi length at each node.
    barrier : float
        κ, force / length.
    activation : float
        ĝ, the gap below which contact acts.
    shape : str
        Section shape (``"round"``: the aspect ratios stay 1).
    compression : (N,) float64
        ``T λ_i / f`` at each node (None: no flattening term).
    smoothing : (N,) float64
        ``G / ℓ_i`` of the edge leaving each node (None: no width-variation term).
    pressing : (N,) float64
        ``P_i λ_i``: stiffness of the spring pulling node i towards the mid-plane (None: no pressing).
    """

    system: YarnSystem
    rest: np.ndarray
    k_stretch: np.ndarray
    bend: np.ndarray
    voronoi: np.ndarray
    barrier: float
    activation: float
    shape: str = "round"
    compression: object = None
    smoothing: object = None
    pressing: object = None

    def sizes(self, aspect) -> tuple:
        """Per-node half-axes ``a, b (N,)`` and their derivatives in the node's aspect ratio ``aspect (N,)``."""
        y, r = self.system.node_yarn(), self.system.radius
        if self.shape == "round":
            one = r[y]
            return one, one, np.zeros_like(one), np.zeros_like(one)
        a, b, da, db = unit_half_axes(self.shape, aspect)
        return a * r[y], b * r[y], da * r[y], db * r[y]

    def chords(self, x) -> np.ndarray:
        """(N,3) chord ``x_{i+1} - x_{i-1}`` at each node (its tangent direction)."""
        sy = self.system
        return x[sy.nxt] + sy.wrap_next - (x[sy.prv] + sy.wrap_prev)

    def gaps(self, x, pairs, a, b, *, parts: bool = False):
        """Gaps of the pairs with node half-axes ``a, b (N,)``.

        Returns
        -------
        g : (K',) float64
            Gaps of the pairs close enough to matter (centre distance below
            both half-widths plus the activation distance; the others are
            farther apart than that).
        extra : tuple or None
            With ``parts``: ``(i, j, D, dist, d, c)``: those pairs, their
            vectors, distances, unit directions and the chords of all nodes.
        """
        i, j, off = pairs
        D = x[j] + off - x[i]
        dist = np.sqrt(np.sum(D * D, axis=1))
        # The support is at most the half-width: farther pairs are apart by more than the activation distance.
        near = np.flatnonzero(dist < np.maximum(a[i], b[i]) + np.maximum(a[j], b[j]) + self.activation)
        i, j, D, dist = i[near], j[near], D[near], dist[near]
        d = D / np.maximum(dist, 1e-300)[:, None]
        c = self.chords(x)
        # Both ends in one call: [i ; j]; only the extents (the derivatives for the active pairs, in evaluate).
        h = oriented_support(np.concatenate([a[i], a[j]]), np.concatenate([b[i], b[j]]),
                             np.concatenate([d, d]), np.concatenate([c[i], c[j]]), derivatives=False)[0]
        K = len(i)
        g = dist - h[:K] - h[K:]
        return g, ((i, j, D, dist, d, c) if parts else None)

    def evaluate(self, x, aspect, pairs, *, gradient: bool = True) -> Evaluation:
        """Energy (and gradient) at node positions ``x (N,3)`` and node aspect ratios ``aspect (N,)`` with ``pairs``."""
        s = self.system
        N = len(x)
        aspect = np.asarray(aspect, dtype=np.float64)
        a, b, da, db = self.sizes(aspect)
        comp = np.zeros(N) if self.compression is None else self.compression
        smooth = np.zeros(N) if self.smoothing is None else self.smoothing
        de = aspect[s.nxt] - aspect
        e_flat = float(np.sum(0.5 * comp * (aspect - 1.0) ** 2) + np.sum(0.5 * smooth * de * de))
        e = x[s.nxt] + s.wrap_next - x
        L = np.sqrt(np.sum(e * e, axis=1))
        u = e / np.maximum(L, 1e-300)[:, None]
        strain = L / self.rest - 1.0
        e_stretch = float(np.sum(0.5 * self.k_stretch * self.rest * strain * strain))
        up = u[s.prv]
        c = np.sum(up * u, axis=1)
        wb = 2.0 * self.bend / self.voronoi
        e_bend = float(np.sum(wb * (1.0 - c)))
        g, geo = self.gaps(x, pairs, a, b, parts=True)
        i, j, D, dist, d, chord = geo
        act = g < self.activation
        min_gap = float(g.min()) if len(g) else float("inf")
        if min_gap <= 0.0 or np.any(aspect < 1.0):
            return Evaluation(float("inf"), None, None, {"stretch": e_stretch, "bend": e_bend,
                                                         "contact": float("inf"), "flatten": e_flat}, None, min_gap)
        ga = g[act]
        gh = self.activation
        e_contact = float(self.barrier * np.sum(-(ga - gh) ** 2 * np.log(ga / gh)))
        e_press = 0.0 if self.pressing is None else float(np.sum(0.5 * self.pressing * x[:, 2] ** 2))
        parts = {"stretch": e_stretch, "bend": e_bend, "contact": e_contact, "flatten": e_flat, "press": e_press}
        total = e_stretch + e_bend + e_contact + e_flat + e_press
        if not gradient:
            return Evaluation(total, None, None, parts, None, min_gap)
        # Edge gradients: stretching, then bending through both edges at each node.
        ge = (self.k_stretch * strain)[:, None] * u
        dE_dc = -wb[:, None]
        Lp = L[s.prv]
        g_prev = dE_dc * (u - c[:, None] * up) / np.maximum(Lp, 1e-300)[:, None]  # on edge prv[i]
        g_next = dE_dc * (up - c[:, None] * u) / np.maximum(L, 1e-300)[:, None]  # on edge i
        ge = ge + g_next
        ge[s.prv] += g_prev  # prv is a permutation: no repeated index
        grad = -ge
        grad[s.nxt] += ge
        if self.pressing is not None:
            grad[:, 2] += self.pressing * x[:, 2]
        # Contact.
        force = np.zeros(N)
        g_aspect = comp * (aspect - 1.0) - smooth * de
        g_aspect[s.nxt] += smooth * de  # nxt is a permutation
        if np.any(act):
            ia, ja, la, dh = i[act], j[act], dist[act], d[act]
            K = len(ia)
            both = oriented_support(np.concatenate([a[ia], a[ja]]), np.concatenate([b[ia], b[ja]]),
                                    np.concatenate([dh, dh]), np.concatenate([chord[ia], chord[ja]]))
            hi = [v[:K] for v in both]
            hj = [v[K:] for v in both]
            db_dg = -self.barrier * (2.0 * (ga - gh) * np.log(ga / gh) + (ga - gh) ** 2 / ga)
            # g = |D| - h_i(d, c_i) - h_j(d, c_j), d = D / |D|.
            dh_dd = hi[1] + hj[1]
            dh_dD = (dh_dd - np.sum(dh_dd * dh, axis=1, keepdims=True) * dh) / la[:, None]
            F = db_dg[:, None] * (dh - dh_dD)
            Fi = -db_dg[:, None] * hi[2]  # on chord c_i = x[nxt_i] - x[prv_i]
            Fj = -db_dg[:, None] * hj[2]
            sy = self.system
            grad += _scatter(ja, F, N) - _scatter(ia, F, N)
            grad += _scatter(sy.nxt[ia], Fi, N) - _scatter(sy.prv[ia], Fi, N)
            grad += _scatter(sy.nxt[ja], Fj, N) - _scatter(sy.prv[ja], Fj, N)
            mag = np.abs(db_dg)
            force = np.bincount(ia, mag, minlength=N) + np.bincount(ja, mag, minlength=N)
            if self.shape != "round":
                # h² = b² (1 - d_t²) + (a² - b²) d_w²: ∂h/∂e = (b b' (1 - d_t² - d_w²) + a a' d_w²) / h.
                dsi = (b[ia] * db[ia] * hi[4] + a[ia] * da[ia] * hi[3]) / hi[0]
                dsj = (b[ja] * db[ja] * hj[4] + a[ja] * da[ja] * hj[3]) / hj[0]
                g_aspect = g_aspect - np.bincount(ia, db_dg * dsi, minlength=N) \
                    - np.bincount(ja, db_dg * dsj, minlength=N)
        return Evaluation(total, grad, g_aspect, parts, force, min_gap)
