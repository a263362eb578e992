"""``python -m linkage_micp.cli``: the ``linkage-micp`` command."""

import sys

from . import main

sys.exit(main())
