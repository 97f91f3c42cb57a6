"""``python -m ddp_pin``: the ``ddp-pin`` command."""

import sys

from .cli import main

sys.exit(main())
