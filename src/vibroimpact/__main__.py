"""``python -m vibroimpact``: the same as the ``vibroimpact`` command."""

import sys

from .cli import main

sys.exit(main())
