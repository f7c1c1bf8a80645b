"""``python -m precompute.bench``: see :mod:`precompute.bench.main`."""

import sys

from .main import main

sys.exit(main())
