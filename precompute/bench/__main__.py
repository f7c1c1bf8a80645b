"""``python -m precompute.bench``: see :mod:`precompute.bench`."""

import sys

from . import main

sys.exit(main())
