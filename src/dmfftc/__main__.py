"""``python -m dmfftc`` is the ``dmfftc`` command."""

import sys

from dmfftc.console import main

sys.exit(main())
