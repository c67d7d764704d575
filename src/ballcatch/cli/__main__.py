"""``python -m ballcatch.cli``."""

import sys

from ballcatch.cli import main

sys.exit(main())
