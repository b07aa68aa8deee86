#!/usr/bin/env python3
"""Write requirements/lock.txt from the running venv: every distribution pip installed,
pinned. The ROS wheels also drop egg-info of their inner packages (rclpy, std_msgs, ...);
those are not PyPI names and are left out. Packages whose pin needs CPython >= 3.11 get a
3.10 alternative."""
import importlib.metadata as md
import pathlib

PY310 = {'numpy': '2.2.6', 'scipy': '1.15.3', 'matplotlib': '3.10.3', 'contourpy': '1.3.2',
         'pillow': '11.3.0'}
HEADER = """# Fully pinned environment of the project (CPython 3.11), installed by scripts/setup.sh.
# Regenerate from a working venv with: .venv/bin/python scripts/freeze_lock.py
# The direct dependencies are listed in requirements/direct.txt.
"""


def main():
    rows = {}
    for dist in md.distributions():
        if (dist.read_text('INSTALLER') or '').strip() != 'pip':
            continue
        name = dist.metadata['Name'].lower().replace('_', '-')
        if name in ('pip',):
            continue
        rows[name] = dist.version
    lines = []
    for name in sorted(rows):
        if name in PY310:
            lines.append(f'{name}=={rows[name]} ; python_version >= "3.11"')
            lines.append(f'{name}=={PY310[name]} ; python_version < "3.11"')
        else:
            lines.append(f'{name}=={rows[name]}')
    out = pathlib.Path(__file__).resolve().parents[1] / 'requirements' / 'lock.txt'
    out.write_text(HEADER + '\n'.join(lines) + '\n')
    print(f'{out}: {len(rows)} pins')


if __name__ == '__main__':
    main()
