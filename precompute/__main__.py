"""``python -m precompute``: see :mod:`precompute.cli`."""

import signal
import sys

from .cli import main
from .core.signals import CANCEL_SIGNALS

status = main()
# The command is over: a cancel during the interpreter's shutdown must not turn its status into "killed".
for s in CANCEL_SIGNALS:
    signal.signal(s, signal.SIG_IGN)
sys.exit(status)
