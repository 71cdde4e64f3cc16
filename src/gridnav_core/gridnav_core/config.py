"""Finding and reading gridnav's YAML configuration (no ROS import).

Every package installs its own files (``share/<package>/config/<file>``);
in a source checkout they all live in the repository's ``config/`` folder.
A file is found, in order:

1. in ``$GRIDNAV_CONFIG_DIR``, when it is set (a whole folder of files, e.g.
   a variant of the physical arena for an experiment);
2. in the ``config/`` folder of the source checkout this module runs from
   (a checkout or an editable install);
3. in ``share/<package>/config`` of any installed ``gridnav_*`` ROS package
   (what ``colcon build`` installs), found through the ament index.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

MODEL_FILE = "gridnav.yaml"


class ConfigError(ValueError):
    """A configuration file is missing, malformed, or holds a wrong value."""


def _checkout_dir() -> Path | None:
    for parent in Path(__file__).resolve().parents:
        if (parent / "config" / MODEL_FILE).is_file():
            return parent / "config"
    return None


def _installed(name: str) -> Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory, get_packages_with_prefixes
    except ImportError:   # no ROS install: only the checkout and the override remain
        return None
    for package in sorted(get_packages_with_prefixes()):
        if package.startswith("gridnav_"):
            path = Path(get_package_share_directory(package)) / "config" / name
            if path.is_file():
                return path
    return None


def config_path(name: str) -> Path:
    """Path of one configuration file, e.g. ``config_path("trainer.yaml")``."""
    override = os.environ.get("GRIDNAV_CONFIG_DIR")
    if override:
        path = Path(override) / name
        if not path.is_file():
            raise ConfigError(f"GRIDNAV_CONFIG_DIR={override!r} holds no {name}")
        return path
    checkout = _checkout_dir()
    if checkout is not None and (checkout / name).is_file():
        return checkout / name
    installed = _installed(name)
    if installed is not None:
        return installed
    raise ConfigError(f"cannot find gridnav's config file {name} (looked in config/ above {Path(__file__).parent} "
                      "and in share/gridnav_*/config of the installed packages); set GRIDNAV_CONFIG_DIR")


def config_dir() -> Path:
    """The folder that holds the model file (for tools that copy the whole set)."""
    return config_path(MODEL_FILE).parent


def read_yaml(path: str | os.PathLike) -> dict[str, Any]:
    """Read a YAML mapping, with an error that names the file on any problem."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"config file {path} is not text: {exc.reason}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"config file {path} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping, not {type(data).__name__}")
    return data


@lru_cache(maxsize=None)
def _cached(path: str) -> dict[str, Any]:
    return read_yaml(path)


def load(name: str | os.PathLike = MODEL_FILE) -> dict[str, Any]:
    """The parsed contents of a config file, by name or path (cached; treat as read-only)."""
    path = Path(name) if os.sep in str(name) else config_path(str(name))
    return _cached(str(path))


def ros_parameters(name: str | os.PathLike, node: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node`` in a ROS 2 parameter file (a name of the config folder, or a path).

    Accepts the ``/node:`` and ``node:`` spellings and merges ``/**:`` defaults.
    """
    data = load(name)
    merged: dict[str, Any] = {}
    for key in ("/**", "**", f"/{node}", node):
        section = data.get(key) or {}
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters", {}), dict):
            raise ConfigError(f"{name}: {key} must hold a ros__parameters mapping")
        merged.update(section.get("ros__parameters", {}))
    if not merged:
        raise ConfigError(f"{name} has no ros__parameters for node {node!r}")
    return merged
