"""``python -m teleop_mj.cli``: the ``teleop-mj`` command line."""
import sys

from teleop_mj.cli import main

sys.exit(main())
