"""``python -m skills``: the ``legs`` command line."""

import sys

from skills.cli import main

sys.exit(main())
