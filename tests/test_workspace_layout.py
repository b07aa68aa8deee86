"""The workspace is laid out as ROS 2 expects, so `colcon build` + `ros2 run` work on a
real Jazzy install, and nothing depends on this project's venv."""
import configparser
import pathlib
import xml.etree.ElementTree as ET

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PYTHON_PACKAGES = ['ring_sensor_sim', 'ring_sensor_daq', 'ring_sensor_estimator',
                   'ring_sensor_analysis']


@pytest.mark.parametrize('pkg', ['ring_sensor_msgs'] + PYTHON_PACKAGES)
def test_package_xml_format_3(pkg):
    root = ET.parse(ROOT / pkg / 'package.xml').getroot()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == pkg
    assert root.findtext('license') == 'Apache-2.0'
    build_type = root.find('export/build_type').text
    assert build_type == ('ament_cmake' if pkg == 'ring_sensor_msgs' else 'ament_python')


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_ament_python_layout(pkg):
    base = ROOT / pkg
    assert (base / 'resource' / pkg).is_file(), 'ament index resource marker'
    assert (base / pkg / '__init__.py').is_file()
    assert (base / 'test').is_dir()
    cfg = configparser.ConfigParser()
    cfg.read(base / 'setup.cfg')
    assert cfg['develop']['script_dir'] == f'$base/lib/{pkg}'
    assert cfg['install']['install_scripts'] == f'$base/lib/{pkg}'


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_installed_as_ros_expects(pkg):
    """After the set-up's colcon build: marker, package.xml and executables in place."""
    install = ROOT / 'install' / pkg
    if not install.exists():
        pytest.fail('install/ missing: run scripts/setup.sh (scripts/test.sh does)')
    assert (install / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg).exists()
    assert (install / 'share' / pkg / 'package.xml').exists()
    setup_py = (ROOT / pkg / 'setup.py').read_text()
    for line in setup_py.splitlines():
        line = line.strip().strip("',")
        if ' = ' in line and ':main' in line:
            exe = line.split(' = ')[0]
            assert (install / 'lib' / pkg / exe).exists(), f'lib/{pkg}/{exe}'


def test_no_dependency_on_the_venv():
    """Packages must not name the project venv or the PyPI wheel layout."""
    offenders = []
    for pkg in ['ring_sensor_msgs'] + PYTHON_PACKAGES:
        for path in (ROOT / pkg).rglob('*'):
            if path.is_file() and path.suffix in {'.py', '.xml', '.cfg', '.txt', '.yaml', '.msg'}:
                text = path.read_text(errors='replace')
                if '.venv' in text or 'site-packages' in text or '/opt/python' in text:
                    offenders.append(str(path.relative_to(ROOT)))
    assert not offenders, offenders
