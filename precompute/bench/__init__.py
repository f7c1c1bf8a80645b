"""Benchmarks: ``python -m precompute.bench [heightfield|geometry|mesh] [--repeat N] [--json FILE]`` (``make bench``).

Figures measured side by side in one run on the same inputs — never used
as timed unit tests. One module per suite: :mod:`.heightfield` (visibility
throughput, thesis Table 6.1), :mod:`.geometry` (tile generation and
rasterization), :mod:`.mesh` (thesis Tables 7.1 and 7.2) with its Cycles
comparison in :mod:`.mesh_cycles`; :mod:`.main` picks the suite,
:mod:`.timing` holds the helpers they share.
"""
