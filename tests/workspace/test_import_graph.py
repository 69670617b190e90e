"""The package import graph: pure libraries stay pure, no package reads another's private names.

Every package is a pure, typed library with a thin rclpy layer on top (README, "Packages"). The
rule that says which modules are that layer (``is_ros_layer``):

- files named ``*_node.py`` (a node and its ``main``) and every module of ``flexlink_ros`` (the
  nodes' shared rclpy plumbing);
- the graph front end: ``flexlink_bringup``'s command line (``cli``, ``commands/*``), its
  in-process composition (``composed``) and its graph client (``episode``);
- the few other modules that need rclpy, named in ``ROS_LAYER`` with the reason.

Every other module is pure: neither it nor anything it imports from the workspace, at module
level or inside a function, imports a ROS client library (``ROS_CLIENT_ROOTS``). The check
parses the sources with ``ast`` (transitively over the workspace's own imports) and then
imports each package's pure modules in a fresh interpreter, which must not load ``rclpy``.

Private names: a module must not import another package's ``_name`` (``from x import _name``,
``x._name``), call another package's private attribute on an object (``plant._step_batch``),
or override or use a private hook of a base class that another package defines (``self._name``
in a subclass). Known violations are listed in ``PRIVATE_ALLOWED`` with their reason; any new
one fails, and so does an entry that no longer occurs (delete it when the refactor lands).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"
PACKAGES = sorted(
    p.parent.name for p in SRC.glob("*/package.xml") if (p.parent / p.parent.name).is_dir()
)

#: Top-level modules of the ROS client libraries a pure library must not import.
ROS_CLIENT_ROOTS = frozenset({"rclpy", "rosidl_runtime_py", "launch", "launch_ros"})

#: flexlink_bringup's graph front end (besides commands/*): CLI, composition, episode client.
FRONT_END = {"flexlink_bringup.cli", "flexlink_bringup.composed", "flexlink_bringup.episode"}

#: ROS-layer modules outside the rule's file names: module -> why it needs rclpy.
ROS_LAYER = {
    "flexlink_tuning.graph": "the tuner's graph backend: scores gains on the running node graph",
    "flexlink_record.live_plot": "flexlink plot --live: subscribes to the running graph",
    "flexlink_bringup.param_check": "checks parameter files against the nodes' own schemas "
    "(PLANT_PARAMS, ...), which live in the node modules",
}

#: Known private-name violations: (module, what ``_violations`` reports) -> reason. Each one must
#: still occur (the test fails on a stale entry: delete it with its fix). None today: the driver
#: is an ArmNode over a BoardArmIO through public hooks (issue 15).
PRIVATE_ALLOWED: dict[tuple[str, str], str] = {}


@dataclass
class Module:
    """One source file of a workspace package, as ``ast`` reads it."""

    name: str  # dotted, e.g. flexlink_sim.plant
    package: str
    path: Path
    tree: ast.Module
    imports: set[str] = field(default_factory=set)  # dotted names, module level and in functions

    @property
    def file(self) -> str:
        return str(self.path.relative_to(SRC))


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC).with_suffix("").parts[1:]  # drop the package directory
    return ".".join(rel[:-1] if rel[-1] == "__init__" else rel)


@cache
def modules() -> dict[str, Module]:
    """Every Python module of the ament_python packages (setup.py and launch files aside)."""
    found: dict[str, Module] = {}
    for package in PACKAGES:
        for path in sorted((SRC / package / package).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            mod = Module(_module_name(path), package, path, tree)
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    mod.imports.update(alias.name for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module:
                    base = node.module
                    if node.level:  # relative: resolve against this module's package
                        parts = mod.name.split(".")
                        keep = len(parts) - node.level + (path.name == "__init__.py")
                        base = ".".join([*parts[:keep], node.module])
                    mod.imports.add(base)
                    # `from pkg import mod` names a submodule when one exists
                    mod.imports.update(f"{base}.{alias.name}" for alias in node.names)
            found[mod.name] = mod
    return found


def is_ros_layer(mod: Module) -> bool:
    """The rule of the module docstring: is ``mod`` part of a package's thin rclpy layer?"""
    stem = mod.path.stem
    return (
        stem.endswith("_node")
        or mod.package == "flexlink_ros"
        or mod.name
        in {"flexlink_bringup.cli", "flexlink_bringup.composed", "flexlink_bringup.episode"}
        or mod.name.startswith("flexlink_bringup.commands")
        or mod.name in ROS_LAYER
    )


def ros_chain(name: str, seen: frozenset[str] = frozenset()) -> list[str] | None:
    """The import chain from workspace module ``name`` to a ROS client library, if any."""
    mod = modules()[name]
    for imported in sorted(mod.imports):
        if imported.split(".")[0] in ROS_CLIENT_ROOTS:
            return [name, imported]
    for imported in sorted(mod.imports):
        if imported in modules() and imported not in seen and imported != name:
            chain = ros_chain(imported, seen | {name})
            if chain:
                return [name, *chain]
    return None


def pure_modules(package: str) -> list[str]:
    return sorted(
        m.name for m in modules().values() if m.package == package and not is_ros_layer(m)
    )


# ---------------------------------------------------------------------------------------------
# Purity


def test_the_rule_sees_every_package_and_its_node_layer() -> None:
    """The rule is not vacuous: each package has pure modules, the node files are ROS layer."""
    assert {"flexlink_sim", "flexlink_control", "flexlink_tuning", "flexlink_record"} <= set(
        PACKAGES
    )
    for package in set(PACKAGES) - {"flexlink_ros"}:  # flexlink_ros is all ROS plumbing
        assert pure_modules(package), f"{package}: no pure module found"
    for name in ("flexlink_sim.plant_node", "flexlink_tuning.tuner_node", "flexlink_tuning.graph"):
        assert is_ros_layer(modules()[name])
        assert ros_chain(name), f"{name} is node layer but the scan sees no rclpy import in it"


@pytest.mark.parametrize("package", PACKAGES)
def test_pure_libraries_import_no_ros_client_library(package: str) -> None:
    """Statically (ast, transitively over the workspace): no pure module reaches rclpy."""
    bad = {name: chain for name in pure_modules(package) if (chain := ros_chain(name))}
    assert not bad, "pure modules that import a ROS client library:\n" + "\n".join(
        " -> ".join(chain) for chain in bad.values()
    )


@pytest.mark.parametrize("package", PACKAGES)
def test_importing_the_pure_libraries_loads_no_rclpy(package: str) -> None:
    """At run time: a fresh interpreter that imports every pure module has no rclpy loaded."""
    code = (
        "import importlib, sys\n"
        f"for m in {pure_modules(package)!r}:\n"
        "    importlib.import_module(m)\n"
        f"roots = {sorted(ROS_CLIENT_ROOTS)!r}\n"
        "print(','.join(sorted(m for m in sys.modules if m.split('.')[0] in roots)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "", f"{package}: importing its pure modules loaded {out.stdout}"


def test_the_run_time_probe_sees_rclpy() -> None:
    """The probe above can fail: it sees rclpy once a node module is imported."""
    code = "import sys, flexlink_tuning.tuner_node\nprint('rclpy' in sys.modules)\n"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "True"


# ---------------------------------------------------------------------------------------------
# Private names


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


@cache
def private_names(package: str) -> frozenset[str]:
    """Private names a package defines: functions, classes, assignments, ``self._x`` attributes."""
    names: set[str] = set()
    for mod in modules().values():
        if mod.package != package:
            continue
        for node in ast.walk(mod.tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names.add(node.name)
            elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                names.add(node.id)
            elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
                names.add(node.attr)
            elif isinstance(node, ast.arg):
                names.add(node.arg)
    return frozenset(n for n in names if _is_private(n))


def _class_private_names(module: str, cls: str, seen: frozenset[str] = frozenset()) -> set[str]:
    """Private methods and ``self._x`` attributes of workspace class ``module.cls`` and its
    workspace bases."""
    mod = modules().get(module)
    if mod is None or f"{module}.{cls}" in seen:
        return set()
    names: set[str] = set()
    for node in mod.tree.body:
        if isinstance(node, ast.ClassDef) and node.name == cls:
            for sub in ast.walk(node):
                if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    names.add(sub.name)
                elif isinstance(sub, ast.Attribute) and _is_self(sub.value):
                    names.add(sub.attr)
            for base in node.bases:
                where = _resolve(mod, base)
                if where:
                    names |= _class_private_names(*where, seen | {f"{module}.{cls}"})
    return {n for n in names if _is_private(n)}


def _is_self(node: ast.expr) -> bool:
    if isinstance(node, ast.Name):
        return node.id in {"self", "cls"}
    return (
        isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "super"
    )


def _resolve(mod: Module, base: ast.expr) -> tuple[str, str] | None:
    """(module, class) of a base class named in ``mod``: defined there or imported by name."""
    if not isinstance(base, ast.Name):
        return None
    for node in mod.tree.body:
        if isinstance(node, ast.ClassDef) and node.name == base.id:
            return mod.name, base.id
        if isinstance(node, ast.ImportFrom) and node.module in modules():
            for alias in node.names:
                if (alias.asname or alias.name) == base.id:
                    return node.module, alias.name
    return None


def _violations(mod: Module) -> set[str]:
    """What in ``mod`` reads or overrides another package's private names."""
    found: set[str] = set()
    own = private_names(mod.package)
    others = set().union(*(private_names(p) for p in PACKAGES if p != mod.package))
    for node in ast.walk(mod.tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            top = node.module.split(".")[0]
            foreign = top in PACKAGES and top != mod.package
            for alias in node.names:
                if foreign and (_is_private(alias.name) or "._" in f".{node.module}"):
                    found.add(f"imports {node.module}.{alias.name}")
        elif isinstance(node, ast.Import):
            for alias in node.names:
                top = alias.name.split(".")[0]
                if top in PACKAGES and top != mod.package and "._" in alias.name:
                    found.add(f"imports {alias.name}")
        elif (
            isinstance(node, ast.Attribute)
            and _is_private(node.attr)
            and not _is_self(node.value)
            and node.attr in others
            and node.attr not in own
        ):
            found.add(f"reads another package's private .{node.attr}")
        elif isinstance(node, ast.ClassDef):
            for base in node.bases:
                where = _resolve(mod, base)
                if where is None or modules()[where[0]].package == mod.package:
                    continue
                hooks = _class_private_names(*where)
                for sub in ast.walk(node):
                    if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and (
                        sub.name in hooks
                    ):
                        found.add(f"{node.name} overrides {where[1]}'s private {sub.name}")
                    elif (
                        isinstance(sub, ast.Attribute)
                        and _is_self(sub.value)
                        and sub.attr in hooks
                        and not any(
                            isinstance(d, (ast.FunctionDef, ast.AsyncFunctionDef))
                            and d.name == sub.attr
                            for d in ast.walk(node)
                        )
                    ):
                        found.add(f"{node.name} uses {where[1]}'s private {sub.attr}")
    return found


def all_violations() -> set[tuple[str, str]]:
    return {(m.name, v) for m in modules().values() for v in _violations(m)}


def test_no_module_reads_another_packages_private_names() -> None:
    found = all_violations()
    new = sorted(found - set(PRIVATE_ALLOWED))
    assert not new, "private names of another package used (make them public API):\n" + "\n".join(
        f"{m}: {v}" for m, v in new
    )
    stale = sorted(set(PRIVATE_ALLOWED) - found)
    assert not stale, "PRIVATE_ALLOWED entries that no longer occur (delete them):\n" + "\n".join(
        f"{m}: {v}" for m, v in stale
    )


def test_the_private_name_check_sees_each_kind_of_violation(tmp_path: Path) -> None:
    """The check is not vacuous: an import, an attribute and an override of a foreign private."""
    plant = modules()["flexlink_sim.plant"]
    source = (
        "from flexlink_sim.plant import Plant, _private_helper\n"
        "from flexlink_sim.plant_node import PlantNode\n\n"
        "def f(plant: Plant) -> None:\n"
        "    plant._drive_array(None)\n\n"
        "class MyNode(PlantNode):\n"
        "    def _sample_and_publish(self, j: int) -> None:\n"
        "        self._publish(0, ())\n"
    )
    fake = Module("flexlink_demo.mod", "flexlink_demo", tmp_path / "mod.py", ast.parse(source))
    assert "_drive_array" in private_names(plant.package)  # a foreign private name, as the plant's
    got = _violations(fake)
    assert "imports flexlink_sim.plant._private_helper" in got
    assert "reads another package's private ._drive_array" in got
    assert "MyNode overrides PlantNode's private _sample_and_publish" in got
    assert "MyNode uses PlantNode's private _publish" in got
