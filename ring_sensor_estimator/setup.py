import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'ring_sensor_estimator'


def share(subdir, pattern):
    """Install files of a package subdirectory to share/<pkg>/<subdir> (empty if none)."""
    files = sorted(f for f in glob(os.path.join(subdir, pattern)) if os.path.isfile(f))
    return [(os.path.join('share', package_name, subdir), files)] if files else []


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={'': ['*.msg', '*.md', '*.yaml', '*.ino', '*.csv']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ] + share('launch', '*.launch.py') + share('config', '*.yaml') + share('doc', '*'),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ring-sensor developers',
    maintainer_email='ring-sensor@example.org',
    description=open('package.xml').read().split('<description>')[1].split('</description>')[0],
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'estimator_node = ring_sensor_estimator.estimator_node:main',
            'calibrate = ring_sensor_estimator.calibrate:main',
        ],
    },
)
