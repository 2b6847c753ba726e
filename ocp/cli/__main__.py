"""``python -m ocp.cli``: the ``getup`` command."""

import sys

from ocp.cli import main

sys.exit(main())
