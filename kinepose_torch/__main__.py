"""``python -m kinepose_torch`` = the ``kinepose`` command."""

import sys

from .cli.main import main

sys.exit(main())
