"""Yarn-level relaxation of periodic tiles (issue 11; Kaldor et al. 2008, "Simulating knitted cloth at the yarn level").

:mod:`.params` holds the ``[weave]`` / ``[knit]`` keys (:class:`RelaxFields`),
:mod:`.model` turns yarn curves into nodes and back, :mod:`.energy` is the
energy (stretching, bending, barrier contact between flattened sections) and
its gradient, :mod:`.solver` a numpy L-BFGS, :mod:`.driver` the minimisation over
node positions and section aspect ratios (:func:`relax_yarns`).
"""

from .driver import MAX_RELAX_ASPECT, RelaxResult, relax_yarns, skeleton_gap
from .params import RELAX_KEYS, RelaxFields

__all__ = ["RelaxFields", "RELAX_KEYS", "RelaxResult", "relax_yarns", "skeleton_gap", "MAX_RELAX_ASPECT"]
