"""Rewrite the build-container paths baked into the ROS wheels' CMake export files.

The PyPI ROS 2 wheels were built in a manylinux container whose Python lives in /opt/python/cp311-cp311;
their `*Export.cmake` files name its include dir and numpy's, so `colcon build` of a message package
fails until those point at this interpreter. Idempotent: files already fixed are left alone.
"""
from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

import numpy

OLD_NUMPY = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"
OLD_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"


def main() -> int:
    share = Path(sys.prefix) / "share"
    new_include = sysconfig.get_paths()["include"]
    new_numpy = numpy.get_include()
    fixed = 0
    for path in share.rglob("*.cmake"):
        text = path.read_text(errors="replace")
        if OLD_NUMPY not in text and OLD_INCLUDE not in text:
            continue
        path.write_text(text.replace(OLD_NUMPY, new_numpy).replace(OLD_INCLUDE, new_include))
        fixed += 1
    print(f"[setup] CMake export files repaired: {fixed}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
