"""``python -m rfemb.cli``: the same as the ``rfemb`` console script."""

import sys

from . import main

sys.exit(main())
