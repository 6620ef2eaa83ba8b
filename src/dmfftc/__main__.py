"""``python -m dmfftc`` is the ``dmfftc`` command."""

import sys

from dmfftc.cli import console

sys.exit(console())
