"""Point the Jazzy wheels' CMake export files at this venv's Python and numpy headers.

The ros-jazzy-* wheels were built in a manylinux image and their exported CMake targets
hard-code that image's interpreter paths, so `rosidl_generate_interfaces` fails at CMake's
generate step ("includes non-existent path"); README, Quick start, says where `make setup`
runs it. Idempotent.
"""

from __future__ import annotations

import pathlib
import sys
import sysconfig

import numpy

BUILDER_PYTHON_INCLUDE = '/opt/python/cp311-cp311/include/python3.11'
BUILDER_NUMPY_INCLUDE = '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include'


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    replacements = {
        BUILDER_PYTHON_INCLUDE: sysconfig.get_paths()['include'],
        BUILDER_NUMPY_INCLUDE: numpy.get_include(),
    }
    changed = 0
    for path in sorted(prefix.glob('share/*/cmake/*.cmake')):
        text = path.read_text()
        new = text
        for old, repl in replacements.items():
            new = new.replace(old, repl)
        if new != text:
            path.write_text(new)
            changed += 1
    print(f'fix_wheel_cmake: {changed} CMake export file(s) rewritten under {prefix}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
