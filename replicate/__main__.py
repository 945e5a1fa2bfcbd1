"""``python -m replicate``: the command line."""

import sys

from replicate.cli import main

sys.exit(main())
