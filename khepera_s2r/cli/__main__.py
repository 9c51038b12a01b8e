"""``python -m khepera_s2r.cli``: the ``khepera-s2r`` command, as a module."""

import sys

from . import main

sys.exit(main())
