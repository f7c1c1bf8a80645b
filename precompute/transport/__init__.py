"""Indirect light in micro geometry: one Method of Dependent Tests engine (thesis 6.2.2–6.2.5, 7.3).

* :mod:`.lookup` — :class:`LookupTable`: per sample and direction, what the
  sample sees (:func:`heightfield_lookup` of heightfield visibility,
  :func:`surface_lookup` of atlas or vertex-table visibility);
* :mod:`.buried` — samples buried inside other geometry, lookups that skip them;
* :mod:`.blocks` — the per-sample specular and Lambert sums as dense blocks;
* :mod:`.engine` — :class:`Transport`: ``run`` (one light, bounce by bounce)
  and ``run_many`` (a batch of lights), one bounce step, energy conservation;
* :mod:`.scatter_regions` — indirect-light maps per light-direction region.
"""

from .buried import buried_samples, skip_buried, unburied_weights
from .engine import BatchResult, Transport, TransportResult
from .lookup import (LookupTable, cosine_weights, heightfield_lookup, solid_angles, surface_lookup, table_from_hits,
                     table_from_taps)

__all__ = [
    "BatchResult", "LookupTable", "Transport", "TransportResult", "buried_samples", "cosine_weights",
    "heightfield_lookup", "skip_buried", "solid_angles", "surface_lookup", "table_from_hits", "table_from_taps",
    "unburied_weights",
]
