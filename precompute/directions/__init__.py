"""Direction sets, their triangulation and lookup, and sphere regions (thesis 6.2.1, 6.3, 6.4, 7.2).

* :mod:`.sets` — :class:`DirectionSet` and the uniform point sets
  (:func:`make`, :func:`sphere`, :func:`hemisphere`, :func:`from_vectors`,
  :func:`fibonacci_vectors`, :func:`table_directions`);
* :mod:`.hull` — spherical Delaunay triangulation (convex hull);
* :mod:`.lookup` — cube-map grid locating a query in its triangle;
* :mod:`.spherical`, :mod:`.checks` — spherical areas, normalization, argument checks;
* :mod:`.regions` — sphere regions around centres and their cosine-power weights.

Every direction is a float64 unit vector in the tile frame (z = macro normal).
"""

from __future__ import annotations

from .sets import (
    DOMAINS,
    METHODS,
    DirectionSet,
    as_vectors,
    fibonacci_vectors,
    from_vectors,
    hemisphere,
    make,
    sphere,
    table_directions,
)
from .spherical import spherical_triangle_area

__all__ = [
    "DOMAINS",
    "METHODS",
    "DirectionSet",
    "as_vectors",
    "fibonacci_vectors",
    "from_vectors",
    "hemisphere",
    "make",
    "spherical_triangle_area",
    "sphere",
    "table_directions",
]
