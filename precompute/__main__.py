"""``python -m precompute``: see :mod:`precompute.cli`."""

import sys

from .cli import main

sys.exit(main())
