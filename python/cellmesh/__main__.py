"""``python -m cellmesh VERB …``: the same command line as the ``cellmesh`` script."""

import sys

from .cli import main

sys.exit(main())
