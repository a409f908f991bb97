"""Where the shipped data is: the MJCF models and the experiment configs, in a checkout or an install.

The repository keeps them at its root (``models/``, ``configs/``); a wheel ships the same folders inside
the package (``teleop_mj/models``, ``teleop_mj/configs``: ``package-dir`` mappings in ``pyproject.toml``,
so nothing is moved). Both are found here, through :mod:`importlib.resources` first (an installed wheel)
and then beside the package (a source checkout on ``PYTHONPATH``, or the editable install, whose
``teleop_mj`` is the checkout's folder). Every module that reads a model or a shipped config asks this one (memory and work estimates are
:mod:`teleop_mj.core.resources`).

A shipped config can be named instead of given as a path: ``fig03_four_channel_contact_sine``,
``fig03_four_channel_contact_sine.yaml`` or ``configs/fig03_four_channel_contact_sine.yaml`` resolve to
the shipped file when no such file exists where the command runs (:func:`find_config`).
"""
from __future__ import annotations

import difflib
import importlib.resources
from pathlib import Path, PurePosixPath

from teleop_mj.errors import ConfigError

__all__ = ["models_dir", "configs_dir", "shipped_configs", "find_config", "resolve_config"]

_CHECKOUT = Path(__file__).resolve().parents[2]  # teleop_mj/config/shipped.py -> the checkout


def _data_dir(name: str) -> Path:
    """The folder ``name`` (``models`` or ``configs``): inside the installed package, else the checkout's."""
    shipped = importlib.resources.files("teleop_mj") / name
    if shipped.is_dir():  # an installed wheel (a real folder: MuJoCo's includes need file paths)
        return Path(str(shipped))
    return _CHECKOUT / name


def models_dir() -> Path:
    """The MJCF models (``teleop/scene.xml``, ``dc_motor/dc_motor.xml``, ...)."""
    return _data_dir("models")


def configs_dir() -> Path:
    """The shipped experiment configs (``*.yaml``, with their ``base/`` and ``data/``)."""
    return _data_dir("configs")


def shipped_configs() -> list[Path]:
    """Every shipped experiment (``configs/*.yaml``, not the ``base/`` files), sorted by name."""
    return sorted(configs_dir().glob("*.yaml"))


def find_config(name: str | Path) -> Path | None:
    """The shipped config called ``name`` (``NAME``, ``NAME.yaml`` or ``configs/NAME.yaml``), or None."""
    parts = PurePosixPath(Path(name).as_posix()).parts
    if len(parts) == 2 and parts[0] == "configs":
        parts = parts[1:]
    if len(parts) != 1 or parts[0] in ("", ".", ".."):
        return None
    stem = parts[0][:-5] if parts[0].endswith(".yaml") else parts[0]
    path = configs_dir() / f"{stem}.yaml"
    return path if path.is_file() else None


def resolve_config(path: str | Path) -> Path:
    """``path`` if it is a file, else the shipped config it names.

    Raises:
        ConfigError: neither (one line, with the closest shipped names).
    """
    p = Path(path)
    if p.is_file():
        return p
    shipped = find_config(p)
    if shipped is not None:
        return shipped
    stem = p.name[:-5] if p.name.endswith(".yaml") else p.name
    close = difflib.get_close_matches(stem, [c.stem for c in shipped_configs()], n=3, cutoff=0.6)
    hint = f" (shipped configs close to it: {', '.join(close)})" if close else ""
    raise ConfigError(f"{path}: no such config file, nor a shipped config of that name{hint}")
