"""``python -m hgam_fly.cli`` is ``hgam-fly``."""

import sys

from hgam_fly.cli import main

sys.exit(main())
