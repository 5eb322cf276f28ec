"""The package's structure: one place per robot, an import graph without cycles, a ROS-free core."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from balancing_ros.models.registry import REGISTRY

PACKAGE = Path(__file__).resolve().parents[1] / "balancing_ros"
CORE = ("models", "optimizers", "service")
ROS_MODULES = ("rclpy", "rcl_interfaces", "std_msgs", "std_srvs", "balancing_interfaces")


def modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports(path: Path, known: set[str]) -> set[str]:
    """The package modules a file imports anywhere (deferred imports too), but for type checks."""
    tree = ast.parse(path.read_text())
    checking = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
        for child in node.body
        for n in ast.walk(child)
    }
    out = set()
    for node in ast.walk(tree):
        if id(node) in checking:
            continue
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                out.add(sub if sub in known else node.module)
    return out


FORMATS = ("urdf",)
"""Model names that are also the name of a file format: outside models/ only their quoted
form (naming the model in code) counts; the format (a balanced URDF written out) may be named."""


def test_no_file_outside_models_names_a_robot() -> None:
    """A new robot is a module in models/ plus one registry line: nothing else names one."""
    names = "|".join(re.escape(n) for n in REGISTRY if n not in FORMATS)
    quoted = "|".join(rf"[\"']{re.escape(n)}[\"']" for n in REGISTRY if n in FORMATS)
    robot = re.compile(rf"({names}|{quoted}|apr[ _-]?20|puma[ _-]?560)", re.IGNORECASE)
    found = []
    for name, path in modules().items():
        if name.startswith("balancing_ros.models"):
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if robot.search(line):
                found.append(f"{path.relative_to(PACKAGE.parent)}:{number}: {line.strip()}")
    assert not found, "\n".join(found)


def test_the_import_graph_has_no_cycle() -> None:
    table = modules()
    graph = {name: imports(path, set(table)) & set(table) for name, path in table.items()}
    done: set[str] = set()

    def visit(name: str, path: list[str]) -> None:
        if name in path:
            cycle = [*path[path.index(name) :], name]
            pytest.fail("import cycle: " + " -> ".join(cycle))
        if name in done:
            return
        for target in sorted(graph[name]):
            visit(target, [*path, name])
        done.add(name)

    for name in sorted(graph):
        visit(name, [])


@pytest.mark.parametrize("folder", CORE)
def test_the_core_imports_no_ros(folder: str) -> None:
    table = modules()
    found = []
    for name, path in table.items():
        if name.startswith(f"balancing_ros.{folder}"):
            ros = {m for m in imports(path, set(table)) if m.split(".")[0] in ROS_MODULES}
            found += [f"{name} imports {m}" for m in sorted(ros)]
    assert not found, found


def test_test_support_is_not_in_the_package() -> None:
    assert not (PACKAGE / "tools").exists()
    assert (PACKAGE.parent / "balancing_dev" / "ros_env.py").exists()


def python_files(*folders: str) -> list[Path]:
    return sorted(p for folder in folders for p in (PACKAGE.parent / folder).rglob("*.py"))


def imported_modules(source: str) -> list[str]:
    """The modules a source imports anywhere (deferred imports too), absolute names only."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append(node.module)
    return found


def test_no_test_module_imports_conftest_or_another_test_module() -> None:
    """Shared helpers live in balancing_dev; conftest keeps fixtures and hooks only."""
    found = [
        f"{path.relative_to(PACKAGE.parent)} imports {module}"
        for path in python_files("test", "bench", "balancing_dev")
        for module in imported_modules(path.read_text())
        if module.split(".")[0] == "conftest" or module.split(".")[0].startswith("test_")
    ]
    assert not found, "\n".join(found)


def path_changes(source: str) -> list[str]:
    """Each use of ``sys.path`` (or ``site.addsitedir``) in a source, as written."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            if (node.value.id, node.attr) in {("sys", "path"), ("site", "addsitedir")}:
                found.append(ast.unparse(node))
        elif isinstance(node, ast.ImportFrom) and node.module in ("sys", "site"):
            found += [
                f"{node.module}.{a.name}" for a in node.names if a.name in ("path", "addsitedir")
            ]
    return found


def test_no_file_in_test_or_bench_touches_the_import_path() -> None:
    """test/ and bench/ import balancing_dev as an installed checkout does: no path tricks."""
    found = [
        f"{path.relative_to(PACKAGE.parent)}: {use}"
        for path in python_files("test", "bench", "balancing_dev")
        for use in path_changes(path.read_text())
    ]
    assert not found, "\n".join(found)
    config = (PACKAGE.parent / "setup.cfg").read_text()
    assert "pythonpath" not in config, "setup.cfg puts a folder on the tests' import path"


def test_the_layout_checks_see_each_form() -> None:
    source = "import sys, site\nsys.path.insert(0, 'x')\nfrom sys import path\n"
    source += "site.addsitedir('y')\ndef f():\n    from test_x import a\n    import conftest\n"
    assert sorted(path_changes(source)) == ["site.addsitedir", "sys.path", "sys.path"]
    assert sorted(imported_modules(source)) == ["conftest", "site", "sys", "sys", "test_x"]


def private_imports(source: str) -> list[str]:
    """``module name`` of each name with a leading underscore (not a dunder) that the source
    imports from a module of the package (``from m import _x``, ``import m._x``, relative)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            names = [("." * node.level + (node.module or ""), a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            names = [tuple(a.name.rpartition(".")[::2]) for a in node.names]
        else:
            continue
        found += [
            f"{m} {n}"
            for m, n in names
            if m.startswith(("balancing_ros", ".")) and n.startswith("_") and not n.startswith("__")
        ]
    return found


def test_no_module_imports_a_private_name_of_another() -> None:
    found = [
        f"{path.relative_to(PACKAGE.parent)}: {line}"
        for path in modules().values()
        for line in private_imports(path.read_text())
    ]
    assert not found, "\n".join(found)


def test_the_private_name_check_sees_each_form() -> None:
    source = "from balancing_ros.models.grid import Arc, _hidden\nfrom . import _d\n"
    source += "import balancing_ros.models._e\nimport _thread\nfrom __future__ import annotations\n"
    assert private_imports(source) == [
        "balancing_ros.models.grid _hidden",
        ". _d",
        "balancing_ros.models _e",
    ]


def eager_imports(path: Path, known: set[str]) -> set[str]:
    """The package modules a file imports when it is imported (module level, not in functions
    or type checks), with the packages those modules are in."""
    tree = ast.parse(path.read_text())
    out: set[str] = set()

    def walk(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                walk(node.orelse)
            elif isinstance(node, ast.If | ast.Try | ast.With):
                for block in ("body", "orelse", "finalbody", "handlers"):
                    for part in getattr(node, block, []):
                        walk(part.body if isinstance(part, ast.ExceptHandler) else [part])
            elif isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    out.add(sub if sub in known else node.module)

    walk(tree.body)
    with_packages = set(out)
    for name in out:
        parts = name.split(".")
        with_packages.update(".".join(parts[:i]) for i in range(1, len(parts)))
    return with_packages & known


@pytest.mark.parametrize("node", ["model_node", "recorder_node"])
def test_a_node_that_runs_no_optimisation_loads_no_optimiser(node: str) -> None:
    """Every test and launch starts these nodes: their start-up imports stay light (the
    optimisers bring scipy.optimize and pymoo)."""
    table = modules()
    graph = {name: eager_imports(path, set(table)) for name, path in table.items()}
    seen, todo = set(), [f"balancing_ros.nodes.{node}"]
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo += sorted(graph[name])
    assert not {n for n in seen if n.startswith("balancing_ros.optimizers")}, sorted(seen)


SLOW_TO_IMPORT = {"scipy.optimize", "scipy.sparse", "scipy.spatial", "scipy.stats", "pymoo"}
"""Packages that cost a node's start-up more than its own modules: imported where they are used
(``optimizers.pymoo_run``, which only a running method imports, may import pymoo at its top)."""


def test_no_module_imports_a_slow_package_at_its_top() -> None:
    table = modules()
    eager = {
        name: sorted(eager_imports(path, SLOW_TO_IMPORT))
        for name, path in table.items()
        if name != "balancing_ros.optimizers.pymoo_run"
    }
    assert {name: found for name, found in eager.items() if found} == {}
    assert eager_imports(table["balancing_ros.optimizers.pymoo_run"], SLOW_TO_IMPORT) == {"pymoo"}
