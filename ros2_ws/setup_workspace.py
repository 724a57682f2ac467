"""Prepare the wheel-based ROS 2 Jazzy environment for colcon (idempotent).

The Jazzy wheels' exported CMake targets name the include directories of the machine that
built them (/opt/python/cp311-cp311/...). CMake refuses imported targets with non-existent
include paths, so rewrite those strings to this interpreter's include directory and numpy's.
Run with the virtual environment's interpreter; prints what it changed.
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PREFIX = "/opt/python/cp311-cp311"


def replacements() -> list[tuple[str, str]]:
    """Return (foreign, local) path pairs, most specific first."""
    return [
        (f"{BUILD_PREFIX}/lib/python3.11/site-packages/numpy/_core/include", numpy.get_include()),
        (f"{BUILD_PREFIX}/include/python3.11", sysconfig.get_paths()["include"]),
    ]


def fix_cmake_files(prefix: Path) -> int:
    """Rewrite foreign include paths in prefix/share/**/*.cmake; return files changed."""
    changed = 0
    for path in (prefix / "share").rglob("*.cmake"):
        text = path.read_text(errors="surrogateescape")
        if BUILD_PREFIX not in text:
            continue
        new = text
        for foreign, local in replacements():
            new = new.replace(foreign, local)
        if new != text:
            path.write_text(new, errors="surrogateescape")
            changed += 1
    return changed


def main() -> int:
    prefix = Path(sys.prefix)
    n = fix_cmake_files(prefix)
    print(f"setup_workspace: rewrote include paths in {n} CMake files under {prefix}/share")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
