"""The package list (everything else is in pyproject.toml): every ``teleop_mj*`` package found on disk,
plus the data folders that pyproject's ``package-dir`` maps into it (``models/``, ``configs/``), which
discovery alone would not see."""
from setuptools import find_packages, setup

setup(packages=find_packages(include=["teleop_mj*"]) + ["teleop_mj.models", "teleop_mj.configs"])
