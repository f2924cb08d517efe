"""Write the negative controls and low-overlap crops (tests/negative_controls.py) as PLY files:

    python scripts/make_negative_controls.py OUT_DIR

They are generated from ../shared/realdata each time, never stored in the repository."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.negative_controls import main

if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
