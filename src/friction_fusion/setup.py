from glob import glob

from setuptools import find_packages, setup

package_name = 'friction_fusion'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={'friction_fusion.sim': ['scenarios/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Friction team',
    maintainer_email='friction@example.com',
    description=open('package.xml').read().split('<description>')[1].split('</description>')[0],
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bag_info = friction_fusion.bags.bag_info:entry',
            'replay = friction_fusion.bags.replay:entry',
            'record = friction_fusion.bags.record:entry',
            'reindex = friction_fusion.bags.reindex:entry',
            'evaluate = friction_fusion.evaluation.evaluate:entry',
            'plot = friction_fusion.evaluation.plot:entry',
            'fusion_node = friction_fusion.fusion.node:entry',
            'offline = friction_fusion.offline.pipeline:entry',
            'simulate = friction_fusion.sim.cli:entry',
            'bench_graph = friction_fusion.bench.graph:entry',
            'batch = friction_fusion.batch.cli:entry',
            'plot-sweep = friction_fusion.batch.plot_sweep:entry',
            'graph = friction_fusion.fusion.graph:entry',
            # ENTRY POINTS
        ],
    },
)
