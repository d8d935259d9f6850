"""``python -m rodocp.cli``: the ``rodocp`` command."""

import sys

from rodocp.cli.main import main

sys.exit(main())
