"""Rewrite the build machine's paths in the ROS wheels' exported CMake files.

The PyPI ROS 2 wheels export CMake targets that name
``/opt/python/cp311-cp311/include/python3.11`` and the numpy include dir of
the machine they were built on; CMake then refuses the imported targets.
This replaces both strings with this interpreter's paths.  Idempotent: a
file is rewritten only while it still contains one of the old strings.

Usage: python fix_cmake_paths.py VENV
"""
from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

OLD_PY_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
OLD_NUMPY_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


def fix(venv: Path) -> int:
    import numpy

    new = {OLD_NUMPY_INCLUDE: numpy.get_include(),
           OLD_PY_INCLUDE: sysconfig.get_paths()["include"]}
    changed = 0
    for path in (venv / "share").rglob("*.cmake"):
        text = path.read_text(errors="surrogateescape")
        if OLD_PY_INCLUDE not in text and OLD_NUMPY_INCLUDE not in text:
            continue
        for old, repl in new.items():  # numpy first: it contains the other prefix
            text = text.replace(old, repl)
        path.write_text(text, errors="surrogateescape")
        changed += 1
    return changed


if __name__ == "__main__":
    n = fix(Path(sys.argv[1]))
    if n:
        print(f"[setup] fixed build-machine paths in {n} CMake files", file=sys.stderr)
