"""The physics/numerics cores must not import rclpy (architecture rule)."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CORE_DIRS = [ROOT / "src/mrdrive_sim/mrdrive_sim/core",
             ROOT / "src/mrdrive_controller/mrdrive_controller/core"]


def _core_modules():
    for d in CORE_DIRS:
        for f in sorted(d.rglob("*.py")):
            yield f


def test_no_core_module_imports_rclpy_statically():
    offenders = []
    for f in _core_modules():
        tree = ast.parse(f.read_text(), filename=str(f))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                if n.split(".")[0] in ("rclpy", "rosidl_runtime_py", "mrdrive_msgs"):
                    offenders.append(f"{f.relative_to(ROOT)} imports {n}")
    assert not offenders, offenders
    assert any(True for _ in _core_modules())


def test_core_imports_with_rclpy_unavailable():
    """Import every core module in a fresh interpreter in which rclpy cannot load."""
    mods = []
    for d, pkg in zip(CORE_DIRS, ["mrdrive_sim.core", "mrdrive_controller.core"]):
        for f in sorted(d.glob("*.py")):
            mods.append(pkg if f.stem == "__init__" else f"{pkg}.{f.stem}")
    code = (
        "import sys\n"
        "sys.modules['rclpy'] = None  # any import of rclpy now raises ImportError\n"
        f"sys.path[:0] = {[str(ROOT / 'src/mrdrive_sim'), str(ROOT / 'src/mrdrive_controller')]!r}\n"
        "import importlib\n"
        f"for m in {mods!r}:\n"
        "    importlib.import_module(m)\n"
        "print('ok', len(sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
