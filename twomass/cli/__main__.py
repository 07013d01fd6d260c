"""``python -m twomass.cli``: the ``twomass`` command."""

import sys

from twomass.cli import main

sys.exit(main())
