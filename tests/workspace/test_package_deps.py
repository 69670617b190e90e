"""Every module a package imports is declared in its package.xml, with the key rosdep resolves.

``rosdep install --from-paths src --ignore-src`` on a ROS machine installs what the
``package.xml`` files declare, nothing else: a node whose import is not declared there fails on
a fresh ROS install even though the pip venv has the module. This test parses every Python file
of each package (``ast``: ``import x``, ``from x import y``, and ``importlib.import_module("x")``
with a literal name, in functions too) and checks each top-level module against the package's
``depend``/``exec_depend`` entries: a workspace or ROS package by its package name, a third-party
library by its rosdep key (``MODULE_KEYS``). An import of a new library fails here until its key
is in ``MODULE_KEYS`` and the package.xml.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_packages_with_prefixes

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"
PACKAGE_XMLS = sorted(SRC.glob("*/package.xml"))
WORKSPACE = {p.parent.name for p in PACKAGE_XMLS}
PROJECT_KEYS = ROOT / "rosdep" / "flexlink.yaml"

#: Third-party module -> the rosdep key a full ROS install resolves it with: the system package
#: (``python3-*``, apt on Debian/Ubuntu) where there is one, else a ``-pip`` key. Keys that the
#: default rosdep sources (rosdistro's python.yaml) may not have are defined in
#: rosdep/flexlink.yaml (README: "Packages").
MODULE_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "rich": "python3-rich",
    "websockets": "python3-websockets",
    "distributed": "python3-distributed",
    "mcap": "python3-mcap-pip",
    "mcap_ros2": "python3-mcap-ros2-support-pip",
    "foxglove": "python3-foxglove-sdk-pip",
    "numba": "python3-numba",
    "control": "python3-control-pip",
}
#: Keys of the default rosdep sources (rosdistro rosdep/python.yaml) that every ROS install has.
UPSTREAM_KEYS = {"python3-numpy", "python3-scipy", "python3-yaml", "python3-matplotlib"}
#: ROS packages that are not in this venv's ament index (not on PyPI: a full ROS install has them).
ROS_NOT_ON_PYPI = {"launch", "launch_ros"}
#: Imports that no rosdep key can provide, with the reason they are left undeclared.
UNDECLARED = {
    "quanser": "Quanser's HIL SDK (board:=quanser only), installed with Quanser's own installer",
}


def _imports(path: Path) -> set[str]:
    """Top-level names of every absolute import in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            found.add(node.args[0].value.split(".")[0])
    return found


def _declared(package_xml: Path) -> set[str]:
    """The run-time dependencies of a package.xml (``depend`` and ``exec_depend``)."""
    root = ET.parse(package_xml).getroot()
    return {
        el.text.strip() for tag in ("depend", "exec_depend") for el in root.iter(tag) if el.text
    }


def _package_imports(package_dir: Path) -> dict[str, list[str]]:
    """module -> files importing it, over the package's Python files (setup.py aside: it runs
    at build time with setuptools, which ament_python's build type brings)."""
    modules: dict[str, list[str]] = {}
    for path in sorted(package_dir.rglob("*.py")):
        if path.name == "setup.py":
            continue
        for module in _imports(path):
            modules.setdefault(module, []).append(str(path.relative_to(package_dir.parent)))
    return modules


@pytest.fixture(scope="module")
def ros_packages() -> set[str]:
    return set(get_packages_with_prefixes()) | ROS_NOT_ON_PYPI | WORKSPACE


def _problems(package_xml: Path, ros_packages: set[str]) -> tuple[list[str], list[str]]:
    """(imports with no known key, declarations the package.xml lacks) of one package."""
    package = package_xml.parent.name
    declared = _declared(package_xml)
    missing, unknown = [], []
    for module, files in sorted(_package_imports(package_xml.parent).items()):
        if module in sys.stdlib_module_names or module == package or module in UNDECLARED:
            continue
        key = module if module in ros_packages else MODULE_KEYS.get(module)
        if key is None:
            unknown.append(f"{module} ({files[0]})")
        elif key not in declared:
            missing.append(f"<exec_depend>{key}</exec_depend>  <!-- {module}: {files[0]} -->")
    return unknown, missing


@pytest.mark.parametrize("package_xml", PACKAGE_XMLS, ids=lambda p: p.parent.name)
def test_every_import_is_declared_in_package_xml(package_xml: Path, ros_packages: set[str]) -> None:
    unknown, missing = _problems(package_xml, ros_packages)
    assert not unknown, (
        f"{package_xml.parent.name}: no rosdep key known for {unknown}: add the module's key to "
        "MODULE_KEYS (python3-<name> if Debian/Ubuntu package it, else python3-<name>-pip in "
        "rosdep/flexlink.yaml) and to the package.xml"
    )
    assert not missing, f"{package_xml.relative_to(ROOT)} lacks:\n" + "\n".join(missing)


def test_every_third_party_key_resolves() -> None:
    """A key not in the default rosdep sources is defined in rosdep/flexlink.yaml."""
    project = yaml.safe_load(PROJECT_KEYS.read_text())
    for key, rules in project.items():
        for distro in ("debian", "ubuntu"):
            rule = rules[distro]
            if key.endswith("-pip"):
                assert rule["pip"]["packages"], (key, distro)
            else:
                assert isinstance(rule, list) and rule, (key, distro)
    used = {k for xml in PACKAGE_XMLS for k in _declared(xml) if k.startswith("python3-")}
    assert used >= set(MODULE_KEYS.values()) - {"python3-pytest"}
    unresolved = sorted(used - UPSTREAM_KEYS - set(project))
    assert not unresolved, f"define {unresolved} in {PROJECT_KEYS.relative_to(ROOT)}"


def test_a_new_import_without_a_declaration_fails(tmp_path: Path, ros_packages: set[str]) -> None:
    """The check sees an undeclared import (also inside a function) and an unknown library."""
    pkg = tmp_path / "flexlink_demo"
    (pkg / "flexlink_demo").mkdir(parents=True)
    (pkg / "package.xml").write_text(
        "<package format='3'><name>flexlink_demo</name>"
        "<exec_depend>python3-numpy</exec_depend><exec_depend>rclpy</exec_depend></package>"
    )
    (pkg / "flexlink_demo" / "mod.py").write_text(
        "import os\nimport numpy as np\nimport rclpy\nfrom std_msgs.msg import String\n\n"
        "def f():\n    from scipy import linalg\n    return importlib.import_module('lmfit')\n"
    )
    unknown, missing = _problems(pkg / "package.xml", ros_packages)
    assert unknown == ["lmfit (flexlink_demo/flexlink_demo/mod.py)"]
    assert [m.split("  ")[0] for m in missing] == [
        "<exec_depend>python3-scipy</exec_depend>",
        "<exec_depend>std_msgs</exec_depend>",
    ]
