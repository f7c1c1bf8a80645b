"""Shadows from visibility: ellipses (thesis 6.3), curvature ellipses (6.4), region fractions (7.2).

* :mod:`.lights` — ray-traced and interpolated shadows toward one light at the samples of any surface;
* :mod:`.ellipses` — a heightfield's interpolated visibility (upper hemisphere), ray-traced shadows and
  shadow ellipses;
* :mod:`.curvature` — directions and ellipses of a heightfield on a bent base;
* :mod:`.fractions` — per-sample unblocked fractions of light regions for general micro geometry.
"""
