"""Textile micro geometry: periodic tiles the light transport runs on (thesis chapter 3).

:mod:`.tile` holds the shared data model (yarn curves, strands, meshes);
:mod:`.bezier` evaluates and samples the Bézier yarn centrelines;
:mod:`.yarn` sweeps plies and fibres along them (in the rotation-minimizing
frames of :mod:`.frames`) and :mod:`.tube` meshes the strands as tubes;
:mod:`.patterns` names weave interlacing patterns; :mod:`.weave` and
:mod:`.knit` build woven and weft-knitted tiles, with round or flattened
yarn cross-sections (:mod:`.sections`) and, on request, relaxed by the
yarn-level energy of :mod:`.relax` (contact pairs from :mod:`.neighbours`); :mod:`.implicit` meshes them
as an implicit surface instead; :mod:`.rasterize` turns any tile into a
heightfield; :mod:`.heightfields` makes heightfield tiles directly (weaves,
corduroy, pleated knit, test surfaces, images); :mod:`.checks` measures
periodicity, watertightness and yarn clearance.
"""
