"""The venv against requirements/lock.txt (run with the venv's python; standard library only).

``python scripts/venv_lock.py extras``  prints the installed distributions the lock does not name
(the bootstrap uninstalls them, so the venv holds the lock and nothing else).
``python scripts/venv_lock.py verify``  exits 1, naming each problem, unless every pin of the lock
is installed at exactly its version, every installed distribution is pinned (or is metadata that
a pinned wheel ships: the ROS wheels carry ``rclpy-7.1.5-py3.11.egg-info`` and the like) and
every requirement of requirements/ros.txt and python.txt is pinned in the lock.
``--lock PATH`` checks against another lock file.
"""

from __future__ import annotations

import argparse
import importlib.metadata as md
import re
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOOSE = (ROOT / "requirements" / "ros.txt", ROOT / "requirements" / "python.txt")
_NAME = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)")


def norm(name: str) -> str:
    """PEP 503 normalized project name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def lock_pins(lock: Path) -> dict[str, str]:
    """Return ``{normalized name: version}`` of every ``name==version`` line of a lock file."""
    pins = {}
    for line in lock.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)(?:\[[^]]*\])?==([^\s;\\]+)", line)
        if m:
            pins[norm(m.group(1))] = m.group(2)
    return pins


def loose_names() -> list[str]:
    """Return the project names the loose files ask for (extras and specifiers dropped)."""
    names = []
    for path in LOOSE:
        for line in path.read_text().splitlines():
            m = _NAME.match(line.split("#", 1)[0].strip())
            if m:
                names.append(norm(m.group(1)))
    return names


def _installed() -> list[tuple[str, str, Path | None, set[str]]]:
    """(name, version, metadata dir, top-level entries of its RECORD) of each distribution.

    Only the venv's own site-packages: the workspace's packages (install/, on PYTHONPATH after
    ``source scripts/env.sh``) are colcon's, not pip's.
    """
    out = []
    paths = sorted({sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]})
    for dist in md.distributions(path=paths):
        path = getattr(dist, "_path", None)
        top = {str(f).split("/", 1)[0] for f in (dist.files or [])}
        out.append((dist.metadata["Name"], dist.version, Path(path) if path else None, top))
    return out


def extras(pins: dict[str, str]) -> list[str]:
    """Return the installed distributions neither pinned nor shipped inside a pinned wheel."""
    dists = _installed()
    owned = set().union(*(top for name, _, _, top in dists if norm(name) in pins))
    return sorted(
        name
        for name, _, path, _ in dists
        if norm(name) not in pins and (path is None or path.name not in owned)
    )


def problems(pins: dict[str, str]) -> list[str]:
    """Return every way the venv and the loose files disagree with the lock."""
    found = []
    have = {norm(name): version for name, version, _, _ in _installed()}
    for name, version in sorted(pins.items()):
        if name not in have:
            found.append(f"{name}=={version} is pinned but not installed")
        elif have[name] != version:
            found.append(f"{name} is installed at {have[name]}, the lock pins {version}")
    found += [f"{name} is installed but not in the lock" for name in extras(pins)]
    found += [
        f"{name} (requirements/*.txt) is not in the lock: run `make lock`"
        for name in loose_names()
        if name not in pins
    ]
    return found


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("extras", "verify"))
    ap.add_argument("--lock", type=Path, default=ROOT / "requirements" / "lock.txt")
    args = ap.parse_args(argv)
    pins = lock_pins(args.lock)
    if args.what == "extras":
        for name in extras(pins):
            print(name)
        return 0
    found = problems(pins)
    for line in found:
        print(f"venv vs {args.lock.name}: {line}", file=sys.stderr)
    if not found:
        print(f"venv matches {args.lock.name}: {len(pins)} pinned packages")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
