"""Check that every asset of ``actlib.assets.REGISTRY`` resolves offline, before any chapter runs.

    python tools/check_assets.py

Exits 1 and names each missing or corrupt file with what to do; ``make book`` and ``make test``
run it first, so a missing file fails in seconds instead of in Chapter 5's first Pinball cell.
"""

import sys

from actlib.assets import main

if __name__ == "__main__":
    sys.exit(main())
