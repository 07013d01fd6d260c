"""Execute the notebook series with papermill; write executed copies, HTML pages and an index.

    python scripts/run_notebooks.py --out reports [--quick] [--data DIR] [--params plant.toml]
                                    [--only 02 03] [--jobs 2]

The logic is the package's (:mod:`twomass.lab.report`, also ``twomass report``); this script is
what ``make report`` and ``make docs`` call.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from twomass.lab.report import NEEDS, PRIORITY, main, startable  # noqa: E402

__all__ = ["NEEDS", "PRIORITY", "main", "startable"]

if __name__ == "__main__":
    sys.exit(main())
