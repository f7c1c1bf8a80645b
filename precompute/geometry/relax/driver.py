"""Relax the yarns of a periodic tile: one minimisation of the yarn-level energy, sections included.

:func:`relax_yarns` starts from the parametric skeleton (a weave's or a
knit's yarn curves, with their starting sections) and minimises the energy of
:mod:`.energy` over the node positions *and* the aspect ratio of every yarn's
section (written ``e = 1 + ζ²``, so the unknown ζ is free and e >= 1) by
L-BFGS (:mod:`.solver`). The aspect ratio is one unknown per node, so a
section can be flatter at a crossing and rounder between crossings (the
energy's width-variation term keeps it smooth along the yarn); it is
written ``σ = s_k + δ_i``, a common part per yarn plus the node's own, so
the minimiser can widen a whole yarn in one step. Rest lengths are the
skeleton's, or the wanted ``length`` per yarn (a knit's loop length, fixed
by the machine, usually shorter than the skeleton's). The contact pairs
(:mod:`..neighbours`) are found
with a cutoff that covers the widest section allowed
(:data:`MAX_RELAX_ASPECT`) and rebuilt whenever a node has moved a quarter
of the neighbour-list skin; a step moves no node by more than that quarter,
so the list is always complete. The energy decreases at every accepted
iteration, and it is infinite for touching yarns, so the relaxed yarns
never touch or interpenetrate at their nodes (the Bézier curves through the
nodes are checked by the builders,
:func:`~precompute.geometry.checks.require_relaxed_apart`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...core.errors import InputError
from ...core.progress import report
from ..neighbours import near_pairs
from ..sections import YarnSection
from .energy import EnergyModel
from .model import YarnSystem, discretize, to_curves
from .params import RelaxFields
from .solver import lbfgs

__all__ = ["RelaxResult", "relax_yarns", "skeleton_gap", "energy_model", "node_aspects", "ContactList",
           "MAX_RELAX_ASPECT"]

#: Largest aspect ratio the flattening gives a section.
MAX_RELAX_ASPECT = 4.0
_NODE_SPACING = 0.7  # node spacing / thinnest yarn radius
_ACTIVATION = 0.1  # contact activation distance ĝ / thinnest yarn radius
_SKIN = 0.5  # neighbour-list skin / thinnest yarn radius
_REACH = 1.1  # neighbour lists cover sections up to this factor wider than at their build
_ZETA0 = 0.05  # smallest starting ζ of a flattening yarn (aspect 1.0025)


@dataclass(frozen=True, eq=False)
class RelaxResult:
    """A relaxed tile's yarns and the record of the minimisation.

    Attributes
    ----------
    curves : tuple of YarnCurve
        Relaxed centrelines (C1 Bézier through the nodes, periodic with the
        skeleton's shifts), carrying their sections.
    aspect : (Y,) float64
        Final mean width / height of each yarn's section (1 for round yarns).
    node_aspect : (N,) float64
        Final width / height at every node (the yarns' sections follow it along their length).
    energies : (K+1,) float64
        Energy at the start and after every accepted iteration (decreasing).
    parts : dict of str to float
        Final ``stretch``, ``bend`` and ``contact`` energies.
    converged : bool
        Whether the force tolerance was met.
    iterations : int
        Minimiser iterations.
    max_force : float
        Largest node force at the end, relative to the largest yarn tension.
    min_gap : float
        Smallest contact gap at the end, scene units (> 0).
    length_ratio : (Y,) float64
        Relaxed polyline length / wanted length (the skeleton's times
        ``length_scale``), per yarn.
    nodes : int
        Nodes of the discretisation.
    """

    curves: tuple
    aspect: np.ndarray
    node_aspect: np.ndarray
    energies: np.ndarray
    parts: dict
    converged: bool
    iterations: int
    max_force: float
    min_gap: float
    length_ratio: np.ndarray
    nodes: int

    def summary(self) -> dict:
        """Plain figures for a tile's ``params`` and reports (JSON types)."""
        return {"iterations": self.iterations, "converged": bool(self.converged), "energy": float(self.energies[-1]),
                "max_force": float(self.max_force), "aspect": [round(float(e), 6) for e in self.aspect],
                "aspect_range": [round(float(self.node_aspect.min()), 6), round(float(self.node_aspect.max()), 6)],
                "length_change": float(np.max(np.abs(self.length_ratio - 1.0))), "nodes": int(self.nodes)}


class ContactList:
    """Neighbour list, rebuilt when a node has moved a quarter of the skin or a section outgrew the list."""

    def __init__(self, model: EnergyModel, skin: float):
        self.model, self.skin = model, skin
        self.x_build = None
        self.reach = 0.0
        self.pairs = None

    def update(self, x, aspect) -> None:
        a, b, _, _ = self.model.sizes(aspect)
        wide = float(np.max(np.maximum(a, b)))
        if self.x_build is None or wide > self.reach or \
                float(np.max(np.abs(x - self.x_build))) > 0.25 * self.skin:
            self.reach = _REACH * wide
            # Nodes move at most a quarter skin each before the next build: pairs come at most half a skin closer.
            cutoff = 2.0 * self.reach + self.model.activation + 0.5 * self.skin
            self.pairs = near_pairs(x, self.model.system.nodes, cutoff, math.pi * np.maximum(a, b))
            self.x_build = x.copy()


def energy_model(system: YarnSystem, fields: RelaxFields, tension, length_scale=None) -> EnergyModel:
    """The :class:`~.energy.EnergyModel` of a node system for the spec's keys and per-yarn tensions ``(Y,)``.

    Rest lengths are the skeleton's edges times ``length_scale (Y,)`` (None:
    1) shortened by the pre-strain ``stretch / 2``; stretching stiffness
    ``T / (stretch / 2)``; bending ``bending · T r²``; barrier activation
    ``0.1 r_min`` with ``κ = 1 / ĝ``; compression ``T λ / flattening`` and
    width variation ``section_smoothing · T r² / ℓ`` (flattened sections only).
    """
    y = system.node_yarn()
    edge = system.edge_lengths(system.points)
    scale = np.ones(len(system.radius)) if length_scale is None else np.asarray(length_scale, dtype=np.float64)
    pre = 0.5 * fields.stretch
    t = tension[y]
    rmin = float(system.radius.min())
    r = system.radius[y]
    voronoi = 0.5 * (edge + edge[system.prv])
    flat = fields.section != "round" and fields.flattening > 0
    rest = edge * scale[y] * (1.0 - pre)
    return EnergyModel(system, rest=rest, k_stretch=t / pre, bend=fields.bending * t * r ** 2,
                       voronoi=voronoi, barrier=1.0 / (_ACTIVATION * rmin),
                       activation=_ACTIVATION * rmin, shape=fields.section if flat else "round",
                       compression=t * voronoi / fields.flattening if flat else None,
                       smoothing=fields.section_smoothing * t * r ** 2 / rest if flat else None,
                       pressing=fields.pressing * t / r ** 2 * voronoi if fields.pressing > 0 else None)


def node_aspects(system: YarnSystem, curves) -> np.ndarray:
    """(N,) aspect ratio of every node from the curves' sections (round: 1; a profile read at the node's knot)."""
    out = np.ones(system.n_nodes)
    m = system.per_segment
    for k, c in enumerate(curves):
        lo, hi = system.start[k], system.start[k + 1]
        if c.section is not None:
            out[lo:hi] = c.section.aspect_at(np.arange(hi - lo) / m)
    return out


def skeleton_gap(curves, period, shape: str) -> float:
    """Smallest contact gap of the nodes of ``curves`` with their sections (the relaxation's start test).

    Parameters
    ----------
    curves : sequence of YarnCurve
        Periodic curves; their sections' aspect ratios are used (round: 1).
    period : (2,) float
    shape : str
        Section shape.

    Returns
    -------
    float
        Scene units; <= 0 where sections touch or interpenetrate.
    """
    curves = tuple(curves)
    rmin = min(c.radius for c in curves)
    system = discretize(curves, period, _NODE_SPACING * rmin)
    model = EnergyModel(system, rest=np.ones(system.n_nodes), k_stretch=np.ones(system.n_nodes),
                        bend=np.zeros(system.n_nodes), voronoi=np.ones(system.n_nodes), barrier=1.0,
                        activation=_ACTIVATION * rmin, shape=shape)
    aspect = node_aspects(system, curves)
    contact = ContactList(model, _SKIN * rmin)
    contact.update(system.points, aspect)
    a, b, _, _ = model.sizes(aspect)
    g, _ = model.gaps(system.points, contact.pairs, a, b)
    return float(g.min()) if len(g) else math.inf


def relax_yarns(curves, period, fields: RelaxFields, tension=None, progress=None, length=None) -> RelaxResult:
    """Relax periodic yarn centrelines (see the module notes).

    Parameters
    ----------
    curves : sequence of YarnCurve
        The parametric skeleton; every curve periodic. Their sections (if
        any, all of ``fields.section``'s shape) are the start.
    period : (2,) float
    fields : RelaxFields
        The spec's section and relaxation keys (a WeaveSpec or KnitSpec).
    tension : (Y,) array_like of float or None
        Relative tension of each yarn (None: all equal); scaled so the
        largest is 1.
    progress : callable or None
        ``(fraction, message)``.
    length : (Y,) array_like of float or None
        Wanted length of one period of each yarn, scene units (None: the
        skeleton's); 0.5..2 times the skeleton's.

    Returns
    -------
    RelaxResult

    Raises
    ------
    InputError
        When the skeleton's yarns already touch or interpenetrate, or the
        wanted length is out of range.
    """
    curves = tuple(curves)
    period = np.asarray(period, dtype=np.float64)
    rmin = min(c.radius for c in curves)
    system = discretize(curves, period, _NODE_SPACING * rmin)
    Y = len(curves)
    tension = np.ones(Y) if tension is None else np.asarray(tension, dtype=np.float64)
    tension = tension / float(tension.max())
    skeleton = system.yarn_lengths(system.points)
    scale = np.ones(Y) if length is None else np.broadcast_to(np.asarray(length, np.float64), (Y,)) / skeleton
    if np.any(~np.isfinite(scale)) or np.any(scale <= 0.5) or np.any(scale > 2.0):
        raise InputError(f"relax: the wanted yarn length must be 0.5..2 times the skeleton's, got "
                         f"{float(np.min(scale)):.4g}..{float(np.max(scale)):.4g}")
    model = energy_model(system, fields, tension, scale)
    flat = model.shape != "round"
    N = system.n_nodes
    aspect0 = node_aspects(system, curves) if flat else np.ones(N)
    skin = _SKIN * rmin
    contact = ContactList(model, skin)

    # The section unknowns are σ = ζ r (scene units, like the node positions): e = 1 + (σ / r)² at every
    # node, σ_i = s_k + δ_i the yarn's common part plus the node's own (the common part lets the minimiser
    # widen a whole yarn in one step; the split is not unique, which L-BFGS does not mind).
    y = system.node_yarn()
    rs = system.radius[y]

    def sigma(z):
        return z[N + y, 0] + z[N + Y:, 0]

    def unpack(z):
        return z[:N], 1.0 + (sigma(z) / rs) ** 2

    def fun(z, gradient=True):
        x, e = unpack(z)
        if np.any(e > MAX_RELAX_ASPECT):
            return float("inf"), None
        ev = model.evaluate(x, e, contact.pairs, gradient=gradient)
        if ev.gradient is None:
            return ev.energy, None
        gs = ev.gradient_aspect * 2.0 * sigma(z) / rs ** 2
        gz = np.zeros((Y + N, 3))
        gz[:Y, 0] = np.bincount(y, gs, minlength=Y)
        gz[Y:, 0] = gs
        return ev.energy, np.concatenate([ev.gradient, gz])

    def move(d):
        # A change Δσ widens a section by about ζ Δσ <= Δσ: count it like a node move.
        return float(np.max(np.sqrt(np.sum(d * d, axis=1))))

    z0 = np.concatenate([system.points, np.zeros((Y + N, 3))])
    if flat:
        # e = 1 + ζ² is stationary at ζ = 0: start a round yarn just off it, so the contact pressure can flatten it.
        s0 = rs * np.sqrt(np.maximum(aspect0 - 1.0, _ZETA0 ** 2))
        z0[N:N + Y, 0] = np.bincount(y, s0, minlength=Y) / np.bincount(y, minlength=Y)
        z0[N + Y:, 0] = s0 - z0[N + y, 0]
    contact.update(*unpack(z0))
    if not np.isfinite(fun(z0, gradient=False)[0]):
        raise InputError("relax: the skeleton's yarns already touch or interpenetrate; use thinner yarns or "
                         "wider spacings")
    result = lbfgs(fun, z0, tolerance=fields.relax_tolerance, max_iterations=fields.relax_iterations,
                   max_step=0.25 * skin, on_step=lambda z: contact.update(*unpack(z)), progress=progress,
                   move=move)
    x, aspect = unpack(result.x)
    contact.update(x, aspect)
    ev = model.evaluate(x, aspect, contact.pairs)
    report(progress, 1.0, f"relax: {result.iterations} iterations, aspect up to {aspect.max():.3f}")
    mean = np.bincount(y, aspect, minlength=Y) / np.bincount(y, minlength=Y)
    sections = [None if not flat else YarnSection.along(fields.section, aspect[system.start[k]:system.start[k + 1]])
                for k in range(Y)]
    if fields.section != "round" and not flat:
        sections = [YarnSection(fields.section, 1.0)] * Y
    gz = np.abs(ev.gradient_aspect) * 2.0 * np.abs(sigma(result.x)) / rs ** 2
    wanted = skeleton * scale
    return RelaxResult(curves=to_curves(system, x, sections), aspect=mean, node_aspect=aspect,
                       energies=result.energies, parts=ev.parts,
                       converged=bool(result.converged), iterations=result.iterations,
                       max_force=max(float(np.max(np.abs(ev.gradient))), float(gz.max())),
                       min_gap=ev.min_gap, length_ratio=system.yarn_lengths(x) / wanted, nodes=N)
