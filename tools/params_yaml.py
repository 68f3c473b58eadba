#!/usr/bin/env python3
"""Write (--write) or check (--check) drgmm_bringup's params files from the settings tables
(drgmm_ros.params_yaml)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drgmm_ros.params_yaml import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
