"""``python -m objchange``."""

import sys

from objchange.cli import main

sys.exit(main())
