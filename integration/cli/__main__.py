"""``python -m integration.cli``: the ``knowledge`` command line."""

import sys

from integration.cli import console_main

sys.exit(console_main())
