from glob import glob

from setuptools import find_packages, setup

package_name = 'vehicle_dynamics_estimator'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.dbc')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Friction team',
    maintainer_email='friction@example.com',
    description=open('package.xml').read().split('<description>')[1].split('</description>')[0],
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            # ENTRY POINTS
            'estimator_node = vehicle_dynamics_estimator.node:entry_point',
            'estimate = vehicle_dynamics_estimator.estimate:entry_point',
            'can_bridge = vehicle_dynamics_estimator.can_bridge:entry_point',
            'import_can = vehicle_dynamics_estimator.can_import:entry_point',
            'can_mapping = vehicle_dynamics_estimator.can_check:entry_point',
        ],
    },
)
