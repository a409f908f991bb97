"""Print the README table of the delayed architectures' seed behaviour (issue 12.7), shipped and tuned.

    PYTHONPATH=. python scripts/seed_behaviour_table.py [CONFIGS_DIR]

Tracking lag and max |x_m - x_s| in free motion, contact gap, peak contact force and f_h / f_e in contact,
for the seed's figure 14/15, 19/20, 26/27 and 31/32 configs and their ``tuned_`` counterparts
(:mod:`teleop_mj.analysis.seed_behaviour`). For reference, the undelayed four-channel (figures 2/3) gives 1 ms,
0.1 cm, 0.0 cm, 31.2 N and 1.00.
"""
from __future__ import annotations

import sys
from pathlib import Path

from teleop_mj.analysis.seed_behaviour import table

if __name__ == "__main__":
    root = Path(__file__).resolve().parents[1]
    print(table(sys.argv[1] if len(sys.argv) > 1 else root / "configs"))
