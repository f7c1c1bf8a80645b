"""Textile micro geometry: periodic tiles the light transport runs on (thesis chapter 3).

:mod:`.heightfields` makes heightfield tiles (weaves, corduroy, pleated knit,
test surfaces, images). Mesh tiles of yarns and knit stitches will live beside it.
"""
