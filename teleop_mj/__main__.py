"""``python -m teleop_mj``: the ``teleop-mj`` command line (:mod:`teleop_mj.cli`)."""
import sys

from teleop_mj.cli import main

sys.exit(main())
