"""ament_python package ted_array_driver: the driver, the simulator and their tools."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'ted_array_driver'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=['ted_array_driver', 'ted_array_driver.*', 'ted_array_sim',
                                    'ted_array_sim.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml') + glob('config/*.dbc'))),
        ('share/' + PACKAGE + '/config/calibration', sorted(glob('config/calibration/*.yaml'))),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    # What pip can give (the ROS packages come from the ROS install: package.xml). Unpinned:
    # an apt install satisfies them with its own versions; requirements.txt pins the venv's.
    install_requires=['setuptools', 'numpy', 'python-can', 'msgpack', 'PyYAML', 'matplotlib',
                      'rosbags', 'mcap'],
    zip_safe=True,
    maintainer='TED array driver maintainers',
    maintainer_email='maintainers@ted-array.dev',
    description='Sensorless temperature estimation and control of a TED/SMA actuator array.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'driver = ted_array_driver.executables:driver',
            'sim = ted_array_driver.executables:sim',
            'record = ted_array_driver.executables:record',
            'calibrate = ted_array_driver.executables:calibrate',
        ],
    },
)
