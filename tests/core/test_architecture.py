"""The architecture's import rules (docs/architecture.md), enforced.

* nothing in the ROS-free core (``mrdrive_core``) imports rclpy or any ROS
  package, statically or at run time;
* inside the core, each stage imports only the stages before it: ``model``
  only ``model``; ``io`` only ``model``/``io``; ``plant`` only ``model``/
  ``io``/``plant``; ``control`` and ``analysis`` never ``plant``,
  ``optimal`` or ``experiments``; ``optimal`` (the limit and the
  receding-horizon law) ``plant``, ``control``, ``analysis``, never
  ``experiments``; ``experiments`` anything but ``envs``; ``envs`` (the
  Gymnasium environments) anything;
* no import circle among the core's modules (function-local imports count);
* ``mrdrive_controller``, ``mrdrive_common`` and ``mrdrive_driver`` never
  import ``mrdrive_sim`` (against the real rig the simulator is not
  installed), and their package.xml do not depend on it;
* the device side of the driver (``mrdrive_driver.device``: backend
  protocol, command gate, pacers) imports no rclpy or ROS package either.
"""
from __future__ import annotations

import ast
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"
CORE = SRC / "mrdrive_core" / "mrdrive_core"
ROS_PACKAGES = ("rclpy", "rosidl_runtime_py", "mrdrive_msgs", "mrdrive_common",
                "mrdrive_sim", "mrdrive_controller", "mrdrive_launch", "rcl_interfaces",
                "builtin_interfaces", "sensor_msgs", "std_msgs", "rosgraph_msgs",
                "ament_index_python")
#: stage -> the stages it may import
ALLOWED = {
    "model": {"model"},
    "io": {"model", "io"},
    "plant": {"model", "io", "plant"},
    "control": {"model", "io", "control"},
    "analysis": {"model", "io", "analysis"},
    "optimal": {"model", "io", "plant", "control", "analysis", "optimal"},
    "experiments": {"model", "io", "plant", "control", "analysis", "optimal", "experiments",
                    "rigs"},
    "envs": {"model", "io", "plant", "control", "analysis", "optimal", "experiments", "envs"},
    "rigs": set(),
    "examples": {"model", "io", "control"},   # user-level laws: the plug-in API, no plant
}


def _modules(root: Path):
    return sorted(root.rglob("*.py"))


def _imports(path: Path, package: str):
    """Absolute names of every import in a module (function-local ones too);
    ``package`` is the dotted package of the module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
                if node.module is None:
                    out += [f"{mod}.{a.name}" for a in node.names]
                else:
                    out.append(mod)
            else:
                out.append(node.module)
    return out


def _package_of(path: Path, src_root: Path) -> str:
    rel = path.relative_to(src_root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    else:
        parts = parts[:-1]
    return ".".join(parts)


def test_core_imports_no_ros_statically():
    offenders = []
    root = SRC / "mrdrive_core"
    for f in _modules(CORE):
        for name in _imports(f, _package_of(f, root)):
            if name.split(".")[0] in ROS_PACKAGES:
                offenders.append(f"{f.relative_to(ROOT)} imports {name}")
    assert not offenders, offenders
    assert len(_modules(CORE)) > 20


def test_core_stages_import_only_earlier_stages():
    root = SRC / "mrdrive_core"
    offenders = []
    for f in _modules(CORE):
        rel = f.relative_to(CORE)
        if len(rel.parts) < 2:
            continue                      # mrdrive_core/__init__.py
        stage = rel.parts[0]
        for name in _imports(f, _package_of(f, root)):
            parts = name.split(".")
            if parts[0] != "mrdrive_core" or len(parts) < 2:
                continue
            if parts[1] not in ALLOWED[stage]:
                offenders.append(f"{rel} ({stage}) imports {name}")
    assert not offenders, offenders


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC / "mrdrive_core").with_suffix("")
    parts = list(rel.parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    """{module: the core modules it imports} over every module of the core,
    function-local imports included (``from pkg import mod`` names the module
    ``pkg.mod`` when that is one, else ``pkg``); a package's own
    ``__init__`` is not an edge of its submodules."""
    mods = {_module_name(f): f for f in _modules(CORE)}
    root = SRC / "mrdrive_core"
    graph = {}
    for name, f in mods.items():
        out = set()
        for imp in _imports(f, _package_of(f, root)):
            # longest prefix that is a module of the core
            parts = imp.split(".")
            while parts and ".".join(parts) not in mods:
                parts.pop()
            target = ".".join(parts)
            if target and target != name and not name.startswith(target + "."):
                out.add(target)
        graph[name] = out
    return graph


def _a_cycle(graph: dict[str, set[str]]):
    """One import circle of ``graph`` as [m0, m1, ..., m0], or None."""
    state, stack = {}, []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_the_cycle_finder_finds_a_circle_and_no_false_one():
    assert _a_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) in (["a", "b", "c", "a"],)
    assert _a_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None
    assert _a_cycle({"a": {"a"}}) == ["a", "a"]


def test_no_import_circle_among_core_modules():
    """The core's module import graph (every import, function-local ones
    too) has no circle: each module can be read and tested after the ones it
    uses."""
    graph = _import_graph()
    assert "mrdrive_core.optimal.limit" in graph
    assert "mrdrive_core.plant.adjoint" in graph["mrdrive_core.optimal.limit"]
    cycle = _a_cycle(graph)
    assert cycle is None, "import circle: " + " -> ".join(cycle)


#: the stages in order: each imports only itself and stages before it
STAGE_ORDER = (("rigs",), ("model",), ("io",), ("plant", "control", "analysis"),
               ("optimal",), ("experiments",), ("envs",))


def test_stage_order_holds_in_the_allowed_table():
    """``ALLOWED`` never lets a stage import a later one of STAGE_ORDER
    (``examples``, user-level laws, stand aside)."""
    rank = {s: i for i, group in enumerate(STAGE_ORDER) for s in group}
    for stage, allowed in ALLOWED.items():
        if stage not in rank:
            continue
        later = {a for a in allowed if rank.get(a, -1) > rank[stage]}
        assert not later, f"{stage} may import the later stage(s) {sorted(later)}"
    assert set(rank) >= set(ALLOWED) - {"examples"}


def test_model_imports_no_plant_and_control_no_plant():
    """The two rules a newcomer most relies on, spelled out on their own."""
    root = SRC / "mrdrive_core"
    for stage, banned in (("model", "plant"), ("control", "plant"), ("analysis", "plant")):
        for f in _modules(CORE / stage):
            for name in _imports(f, _package_of(f, root)):
                assert not name.startswith(f"mrdrive_core.{banned}"), (f, name)


def test_controller_side_never_imports_the_simulator():
    offenders = []
    for pkg in ("mrdrive_controller", "mrdrive_common", "mrdrive_core", "mrdrive_driver"):
        root = SRC / pkg
        for f in _modules(root / pkg):
            for name in _imports(f, _package_of(f, root)):
                if name.split(".")[0] == "mrdrive_sim":
                    offenders.append(f"{f.relative_to(ROOT)} imports {name}")
        deps = {e.text for e in ET.parse(root / "package.xml").getroot()
                if e.tag.endswith("depend")}
        assert "mrdrive_sim" not in deps, f"{pkg}/package.xml depends on mrdrive_sim"
    assert not offenders, offenders


def test_core_imports_with_rclpy_unavailable():
    """Import every core module in a fresh interpreter in which rclpy and the
    ROS packages cannot load."""
    mods = []
    for f in _modules(CORE):
        rel = f.relative_to(SRC / "mrdrive_core").with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods.append(".".join(parts))
    code = (
        "import sys\n"
        f"for name in {list(ROS_PACKAGES)!r}:\n"
        "    sys.modules[name] = None  # any import of these now raises ImportError\n"
        f"sys.path[:0] = {[str(SRC / 'mrdrive_core')]!r}\n"
        "import importlib\n"
        f"for m in {mods!r}:\n"
        "    importlib.import_module(m)\n"
        "print('ok', len(sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr


DEVICE = SRC / "mrdrive_driver" / "mrdrive_driver" / "device"


def test_driver_device_side_imports_no_ros():
    """Below mrdrive_driver.device: the core and the device side only, no rclpy."""
    root = SRC / "mrdrive_driver"
    offenders = []
    for f in _modules(DEVICE):
        for name in _imports(f, _package_of(f, root)):
            top = name.split(".")[0]
            if top in ROS_PACKAGES or (top == "mrdrive_driver"
                                       and not name.startswith("mrdrive_driver.device")):
                offenders.append(f"{f.relative_to(ROOT)} imports {name}")
    assert not offenders, offenders
    assert len(_modules(DEVICE)) >= 4


def test_driver_device_side_imports_with_rclpy_unavailable():
    mods = ["mrdrive_driver.device." + f.stem for f in _modules(DEVICE) if f.stem != "__init__"]
    code = (
        "import sys\n"
        f"for name in {list(ROS_PACKAGES)!r}:\n"
        "    sys.modules[name] = None\n"
        f"sys.path[:0] = {[str(SRC / 'mrdrive_core'), str(SRC / 'mrdrive_driver')]!r}\n"
        "import importlib\n"
        f"for m in {mods!r}:\n"
        "    importlib.import_module(m)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr


def _cli_imports(path: Path):
    """(enclosing function or "<module>", line) of each import of mrdrive_cli in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []

    def visit(node, where):
        for child in ast.iter_child_nodes(node):
            inner = child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) \
                else where
            names = []
            if isinstance(child, ast.Import):
                names = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom) and child.level == 0:
                names = [child.module or ""]
            if any(n == "mrdrive_cli" or n.startswith("mrdrive_cli.") for n in names):
                found.append((where, child.lineno))
            visit(child, inner)

    visit(tree, "<module>")
    return found


def test_bench_and_tests_use_the_cli_only_to_test_it():
    """The launch library is a package (issue 25): bench/ never imports the
    CLI, and a test imports it only to test a command (in test_cli*.py, or
    in a test function named for the CLI or a command)."""
    bad = []
    for path in sorted((ROOT / "bench").rglob("*.py")):
        bad += [f"{path.relative_to(ROOT)}:{line}" for _, line in _cli_imports(path)]
    for path in sorted((ROOT / "tests").rglob("*.py")):
        if path.name.startswith("test_cli"):
            continue
        bad += [f"{path.relative_to(ROOT)}:{line} ({where})" for where, line in _cli_imports(path)
                if not ("cli" in where or "command" in where)]
    assert not bad, bad
