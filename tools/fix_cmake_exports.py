"""Point the message wheels' exported CMake targets at this interpreter's include folders.

The ros-jazzy message wheels were built elsewhere; their
``share/*/cmake/export_*__rosidl_generator_pyExport.cmake`` files name the Python and numpy
include folders of the build machine, which makes cmake's generate step fail here. This
rewrites those paths to ``sysconfig``'s include folder and ``numpy.get_include()``.
Idempotent: files that already point here are left untouched.
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

PATTERN = re.compile(r'(INTERFACE_INCLUDE_DIRECTORIES\s+")([^"]*)(")')


def fix(prefix: Path) -> int:
    """Rewrite the export files under ``prefix/share``; return how many files changed."""
    wanted = f"{sysconfig.get_paths()['include']};{numpy.get_include()}"
    changed = 0
    for path in sorted(prefix.glob("share/*/cmake/export_*__rosidl_generator_pyExport.cmake")):
        text = path.read_text()
        new = PATTERN.sub(lambda m: m.group(1) + wanted + m.group(3), text)
        if new != text:
            path.write_text(new)
            changed += 1
    return changed


if __name__ == "__main__":
    count = fix(Path(sys.argv[1] if len(sys.argv) > 1 else sys.prefix))
    print(f"fix_cmake_exports: {count} file(s) updated")
