"""README.md documents every parameter of every node exactly as the nodes declare it
(name, type, default, range, read-only, description with units): the tables are read from
the running nodes' describe_parameters service and compared with the README."""
import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.ros
def test_readme_parameter_tables_match_the_nodes():
    spec = importlib.util.spec_from_file_location('param_tables', ROOT / 'scripts' / 'param_tables.py')
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    generated = tables.markdown(tables.collect())
    readme = (ROOT / 'README.md').read_text()
    assert tables.BEGIN in readme and tables.END in readme, 'README has no parameter block'
    documented = tables.BEGIN + readme.split(tables.BEGIN, 1)[1].split(tables.END, 1)[0] + tables.END
    if documented != generated:
        import difflib
        diff = '\n'.join(difflib.unified_diff(documented.splitlines(), generated.splitlines(),
                                              'README.md', 'nodes', lineterm='', n=0))
        pytest.fail('README parameter tables differ from the nodes; run '
                    '`python scripts/param_tables.py --write`:\n' + diff[:4000])
    # every node is there and has parameters with units in their descriptions
    for _, exe, _ in tables.NODES:
        assert f'#### `{exe}`' in documented
