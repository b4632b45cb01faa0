"""Build script of the navkf_ros ament_python package."""

from glob import glob
import os
import runpy

from setuptools import find_packages, setup

PACKAGE = 'navkf_ros'
HERE = os.path.dirname(os.path.abspath(__file__))

# The executables' one table (navkf_ros/installation.py), read without importing the package.
CONSOLE_SCRIPTS = runpy.run_path(
    os.path.join(HERE, PACKAGE, 'installation.py'))['console_scripts']()

#: the scripts installed to share/navkf_ros/scripts
RUNTIME_SCRIPTS = ['scripts/bringup_fake.sh', 'scripts/bringup_robot.sh']

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/params', glob('params/*.yaml') + glob('params/*.xml')),
        # Only what runs on a robot: the bring-ups (the test, environment and demo
        # scripts are the repository's, for development).
        ('share/' + PACKAGE + '/scripts', RUNTIME_SCRIPTS),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='navkf_ros maintainers',
    maintainer_email='maintainers@navkf-ros.org',
    description='Kalman-filter dead reckoning and quadratic-curve path tracking for a '
                'differential-drive robot with encoders and a CruizCore gyro.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': CONSOLE_SCRIPTS},
)
