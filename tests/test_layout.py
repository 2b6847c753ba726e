"""The architecture the folders show: a core that imports no application, and no import cycles.

Every import statement of every module under ocp/ counts, those inside functions too.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import ocp

ROOT = Path(ocp.__file__).parent
#: The subpackages and modules built on the core (README, "Where things go").
APPLICATIONS = ("ocp.strategies", "ocp.fidelity", "ocp.mpc", "ocp.explore", "ocp.humanoid", "ocp.engines",
                "ocp.planner", "ocp.cli", "ocp.catalog")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(path): path for path in ROOT.rglob("*.py")}


def imported(name: str, path: Path) -> set[str]:
    """The ocp modules ``name`` imports (a ``from package import module`` names the module)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolved against this module's package
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{anchor}.{base}" if base else anchor
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base for alias in node.names]
        else:
            continue
        out.update(t for t in targets if t in MODULES and t != name)
    return out


GRAPH = {name: imported(name, path) for name, path in MODULES.items()}


def is_application(name: str) -> bool:
    return any(name == app or name.startswith(app + ".") for app in APPLICATIONS)


def test_the_core_imports_no_application():
    core = [name for name in GRAPH if not is_application(name) and name != "ocp"]
    assert "ocp.problem" in core and "ocp.transcriptions.midpoint" in core and "ocp.task_file" in MODULES
    wrong = {name: sorted(t for t in GRAPH[name] if is_application(t)) for name in core}
    assert not {k: v for k, v in wrong.items() if v}, wrong
    # the top level loads its applications lazily, by name, when first used (it imports only the core)
    assert not [t for t in GRAPH["ocp"] if is_application(t)]


def test_no_module_imports_itself_back():
    """No import cycles among ocp's modules: a depth-first search finds no back edge."""
    state, cycles = {}, []

    def visit(name, stack):
        state[name] = "open"
        for target in sorted(GRAPH[name]):
            if state.get(target) == "open":
                cycles.append(stack[stack.index(target):] + [target])
            elif target not in state:
                visit(target, stack + [target])
        state[name] = "done"

    for name in sorted(GRAPH):
        if name not in state:
            visit(name, [name])
    assert not cycles, cycles


def test_importing_ocp_loads_the_core_only():
    code = ("import sys, ocp\n"
            "task = ocp.Task('t', start=(0.0,), goal=(1.0,), contacts=(), costs=(ocp.Torque((1.0,)),))\n"
            f"apps = {APPLICATIONS!r}\n"
            "print(sorted(m for m in sys.modules if m.startswith(apps) or m in ('distributed', 'dask')))\n"
            "ocp.humanoid_task  # an application's name, loaded on first use\n"
            "print('ocp.humanoid' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split("\n")[:2] == ["[]", "True"], out.stdout
