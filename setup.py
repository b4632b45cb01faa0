"""Build script of the navkf_ros ament_python package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'navkf_ros'

# One entry per executable; `ros2 run navkf_ros <name>` finds them under lib/navkf_ros.
CONSOLE_SCRIPTS = [
    'gyro_driver = navkf_ros.nodes.gyro_driver:main',
    'motor_bridge = navkf_ros.nodes.motor_bridge:main',
    'ekf_node = navkf_ros.nodes.ekf_node:main',
    'quadratic_controller = navkf_ros.nodes.quadratic_controller:main',
    'fake_hardware = navkf_ros.nodes.fake_hardware:main',
    'send_goal = navkf_ros.tools.send_goal:main',
    'navkf_bench = navkf_ros.bench.cli:main',
    'navkf_record = navkf_ros.tools.record:main',
    'navkf_replay = navkf_ros.tools.replay:main',
    'navkf_setup = navkf_ros.tools.setup.cli:main',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/params', glob('params/*.yaml') + glob('params/*.xml')),
        ('share/' + PACKAGE + '/scripts', glob('scripts/*.sh')),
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
