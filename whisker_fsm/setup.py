from glob import glob

from setuptools import find_packages, setup

package_name = 'whisker_fsm'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='whisker_slam maintainers',
    maintainer_email='whisker-slam@example.org',
    description=('The exploration finite state machine of Fox et al. 2012 '
                 '(FWD_1, HIT_1, FWD_2, HIT_2, ABORT, BACK, TURN).'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'fsm = whisker_fsm.fsm_node:main',
        ],
    },
)
