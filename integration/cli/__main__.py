"""``python -m integration.cli``: the ``knowledge`` command line."""

import sys

from integration.cli import main

sys.exit(main())
