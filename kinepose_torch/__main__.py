"""``python -m kinepose_torch`` = the ``kinepose`` command."""

import sys

from .cli import main

sys.exit(main())
