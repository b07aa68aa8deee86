"""Every installed launch file imports and builds its launch description, with the
arguments the integration guide promises. Needs the ROS `launch` and `launch_ros`
packages, which are not on PyPI: skipped (with the reason) where they are not importable,
run on a real ROS 2 Jazzy install."""
import importlib.util
import os
import pathlib

import pytest

try:
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument
    import launch_ros  # noqa: F401
    LAUNCH_ERROR = None
except ImportError as exc:  # not on PyPI: see the README
    LAUNCH_ERROR = f'ROS launch/launch_ros not importable ({exc}); run on a ROS 2 install'

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAUNCH_FILES = sorted(ROOT.glob('ring_sensor_*/launch/*.launch.py'))
COMMON_ARGUMENTS = {'namespace', 'params_file', 'record', 'bag_path'}


def test_launch_files_exist():
    names = {p.name for p in LAUNCH_FILES}
    assert {'beam_experiment.launch.py', 'ring_pipeline.launch.py', 'two_rings.launch.py',
            'daq_bringup.launch.py'} <= names


@pytest.mark.skipif(LAUNCH_ERROR is not None, reason=LAUNCH_ERROR or '')
@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_description_builds(path):
    spec = importlib.util.spec_from_file_location(path.stem.replace('.', '_'), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    assert isinstance(description, LaunchDescription)
    declared = {e.name for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    if path.name != 'two_rings.launch.py':
        assert COMMON_ARGUMENTS <= declared, COMMON_ARGUMENTS - declared
    # Installed where ros2 launch looks for it.
    pkg = path.parts[-3]
    assert (ROOT / 'install' / pkg / 'share' / pkg / 'launch' / path.name).exists() or \
        os.environ.get('RING_SENSOR_SKIP_INSTALL_CHECK')
