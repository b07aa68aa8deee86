#!/usr/bin/env python3
"""Write requirements/lock.txt: every distribution pip installed in working venvs, pinned.

    .venv/bin/python scripts/freeze_lock.py [--py310 /path/to/venv310/bin/python]

The main resolution comes from the running interpreter (CPython >= 3.11). Some pinned
releases need CPython >= 3.11 (numpy 2.4, scipy 1.17, apsw, ...), so a second resolution
made on CPython 3.10 (``pip install -r requirements/direct.txt`` with the same ROS pins)
can be merged in: where the two differ, each pin gets a ``python_version`` marker.
The ROS wheels also drop egg-info of their inner packages (rclpy, std_msgs, ...); those are
not PyPI names and are left out.
"""
import argparse
import json
import pathlib
import subprocess
import sys

HEADER = """# Fully pinned environment of the project, installed by scripts/setup.sh.
# CPython >= 3.11: the main resolution; CPython 3.10: the pins marked python_version < "3.11".
# Regenerate with: .venv/bin/python scripts/freeze_lock.py --py310 <venv310>/bin/python
# The direct dependencies are listed in requirements/direct.txt.
"""
_FREEZE = r'''
import importlib.metadata as md, json
rows = {}
for dist in md.distributions():
    if (dist.read_text('INSTALLER') or '').strip() != 'pip':
        continue
    name = dist.metadata['Name'].lower().replace('_', '-')
    if name != 'pip':
        rows[name] = dist.version
print(json.dumps(rows))
'''


def freeze(python):
    return json.loads(subprocess.check_output([python, '-c', _FREEZE], text=True))


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--py310', help='python of a CPython 3.10 venv resolved from direct.txt')
    args = ap.parse_args()
    main_rows = freeze(sys.executable)
    old_rows = freeze(args.py310) if args.py310 else {}
    lines = []
    for name in sorted(set(main_rows) | set(old_rows)):
        new, old = main_rows.get(name), old_rows.get(name)
        if not old_rows or new == old or old is None:
            # one-sided on 3.11+ only: pip's legacy installs (empy) leave no INSTALLER
            # record, so keep the pin for every version
            lines.append(f'{name}=={new}')
            continue
        if new:
            lines.append(f'{name}=={new} ; python_version >= "3.11"')
        if old:
            lines.append(f'{name}=={old} ; python_version < "3.11"')
    out = pathlib.Path(__file__).resolve().parents[1] / 'requirements' / 'lock.txt'
    out.write_text(HEADER + '\n'.join(lines) + '\n')
    print(f'{out}: {len(lines)} pins ({len(main_rows)} main, '
          f'{sum(1 for n in old_rows if old_rows[n] != main_rows.get(n))} differ on 3.10)')


if __name__ == '__main__':
    main()
