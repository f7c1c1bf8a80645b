"""Prism/plane slicing of volumetric textures over meshes (thesis chapter 10), on the CPU.

``Prisms`` extrudes a mesh along its normals; ``view_planes`` gives the
back-to-front stack of planes orthogonal to the view; ``slice`` cuts all
prisms with one plane (the software algorithm of 10.3, vectorised);
``slice_edges`` is its classification half (what the hybrid algorithm of
10.4 keeps on the CPU); ``hardware`` builds the six fake vertices per prism
of 10.5 and emulates their vertex program; ``mips`` builds the mip levels
of RGBA volumes and the level a pixel reads; ``reference`` is the CPU
ray-marched reference; ``silhouette`` the sleeve of the knitwear silhouette
check (exact shell mapping, CPU shell layers, the see-through metric).
The GPU side lives in ``addon/gpu/`` and ``shaders/slicing/``.
"""

from . import hardware, mips, reference, scenes, silhouette
from .planes import PlaneStack, view_planes
from .prisms import Prisms, folded, safe_thickness
from .software import ABOVE, BELOW, EDGE_ENDS, WITHIN, Polygons, classify, slice, slice_edges

__all__ = ["Prisms", "folded", "safe_thickness", "PlaneStack", "view_planes", "Polygons", "classify", "slice",
           "slice_edges", "hardware", "mips", "reference", "scenes", "silhouette", "ABOVE", "WITHIN", "BELOW",
           "EDGE_ENDS"]
