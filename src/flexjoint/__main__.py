"""``python -m flexjoint``: the same as the ``flexjoint`` command."""

import sys

from .cli import console_main

sys.exit(console_main())
