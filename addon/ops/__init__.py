"""Operators: thin adapters from Blender data to the backend (``loomlight.<verb_noun>``).

:mod:`.jobs` runs long backend work in a worker process (or blocking);
:mod:`.bake_heightfield`, :mod:`.bake`, :mod:`.add_tile`, :mod:`.load_bundle`
and :mod:`.materials` hold the operators, one concern each.
"""
