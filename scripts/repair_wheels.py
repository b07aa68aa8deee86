#!/usr/bin/env python3
"""Repair the CMake exports of the ROS 2 Jazzy PyPI wheels inside a virtual environment.

The wheels were built in a manylinux container, and their exported CMake targets
(``share/*/cmake/*Export.cmake``) name that container's Python and NumPy include
directories (``/opt/python/cp311-cp311/include/python3.11`` and
``.../site-packages/numpy/_core/include``). CMake refuses imported targets whose
include directories do not exist, so ``colcon build`` of any interface package fails.

This rewrites those paths to the running interpreter's real include directories, in
place, inside the environment only (nothing outside ``sys.prefix`` is touched, and
``/opt`` is never created). It is idempotent: a second run changes nothing.
"""
import pathlib
import re
import sys
import sysconfig

import numpy

PY_INCLUDE = re.compile(r'/opt/python/cp3\d+-cp3\d+/include/python3\.\d+')
NP_INCLUDE = re.compile(
    r'/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/_core/include')


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    if prefix == pathlib.Path(sys.base_prefix):
        print('repair_wheels: refusing to edit a non-virtual environment', file=sys.stderr)
        return 2
    py_include = sysconfig.get_paths()['include']
    np_include = numpy.get_include()
    for path in (py_include, np_include):
        if not pathlib.Path(path, 'Python.h' if path == py_include else 'numpy').exists():
            print(f'repair_wheels: include directory {path} is incomplete '
                  '(install the python3-dev headers)', file=sys.stderr)
            return 1
    changed = 0
    for cmake in prefix.glob('share/*/cmake/*.cmake'):
        text = cmake.read_text()
        # The numpy path contains the python prefix: replace it first.
        new = NP_INCLUDE.sub(np_include, text)
        new = PY_INCLUDE.sub(py_include, new)
        if new != text:
            cmake.write_text(new)
            changed += 1
    print(f'repair_wheels: {changed} CMake export file(s) repaired '
          f'(python include {py_include}, numpy include {np_include})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
