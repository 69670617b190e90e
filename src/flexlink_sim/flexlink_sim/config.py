"""Where the project's ``config/`` files are: the one lookup of every config file.

Presets (``link2``), tuning settings (``tuning``), ``graph.yaml``, ``fastdds.xml`` and the gains
are all found here, in this order:

1. ``$FLEXLINK_CONFIG_DIR`` (a user's own directory);
2. the installed share directory of ``flexlink_bringup`` (where ``colcon build`` puts
   ``config/``; what ``ros2 launch`` and ``ros2 run`` use);
3. the nearest ``config/`` directory above this file (a source checkout that was not built).

The lookup is per file: a file missing from one directory is looked for in the next. This is the
one run-time arrow from the physics package to ``flexlink_bringup`` (which installs ``config/``),
and it is a share-directory lookup, not an import; ``ament_index_python`` is optional.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["CONFIG_DIR_VARIABLE", "config_dirs", "config_file"]

#: The environment variable that names a config directory searched first.
CONFIG_DIR_VARIABLE = "FLEXLINK_CONFIG_DIR"


def config_dirs() -> list[Path]:
    """Return the config directories in lookup order (see the module docstring)."""
    dirs: list[Path] = []
    env = os.environ.get(CONFIG_DIR_VARIABLE)
    if env:
        dirs.append(Path(env))
    try:
        from ament_index_python.packages import (  # noqa: PLC0415 (optional dependency)
            get_package_share_directory,
        )

        dirs.append(Path(get_package_share_directory("flexlink_bringup")) / "config")
    except Exception:  # ament index absent or flexlink_bringup not installed
        pass
    source = next(
        (p / "config" for p in Path(__file__).resolve().parents if (p / "config").is_dir()), None
    )
    if source is not None:
        dirs.append(source)
    return dirs


def config_file(relative: str | os.PathLike[str]) -> Path:
    """Return the first existing ``<dir>/<relative>`` of :func:`config_dirs`, symlinks resolved.

    Resolved: a symlink install's share directory points at the source tree's file, and that
    file (the one to edit) is what logs, bags and error messages name.

    Raises
    ------
    FileNotFoundError
        Naming every place looked in.
    """
    candidates = [d / relative for d in config_dirs()]
    for path in candidates:
        if path.is_file():
            return path.resolve()
    raise FileNotFoundError(
        f"config file {os.fspath(relative)!r} not found in: "
        f"{', '.join(str(c) for c in candidates) or 'nowhere'}"
    )
