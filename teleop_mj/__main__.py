"""``python -m teleop_mj``: the ``teleop-mj`` command line, run as ``python -m teleop_mj.cli`` would run it
(the top-level package itself never imports the CLI)."""
import runpy

runpy.run_module("teleop_mj.cli", run_name="__main__", alter_sys=True)
