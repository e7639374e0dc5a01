"""ament_python package: `colcon build` and `pip install .` both work."""
import re
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'ddl_ros'
#: One version source: package.xml (what ROS tools read).
VERSION = re.search(r'<version>([^<]+)</version>', (Path(__file__).parent / 'package.xml').read_text()).group(1)

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(include=['ddl_core', 'ddl_core.*', 'ddl_ros', 'ddl_ros.*']),
    package_data={'ddl_core': ['weights/*.pt']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml') + glob('config/*.xml')),
        (f'share/{PACKAGE}/config/train', glob('config/train/*.yaml')),
        (f'share/{PACKAGE}/launch', glob('launch/*.py')),
    ],
    install_requires=['numpy', 'numba', 'opencv-python-headless', 'PyYAML', 'torch', 'rosbags', 'matplotlib', 'tqdm'],
    # onnx: ddl-export and the onnx_model backend; bench: bench/accuracy.py's real Motorcycle pair.
    extras_require={'test': ['pytest'], 'onnx': ['onnx', 'onnxruntime'], 'bench': ['scikit-image']},
    zip_safe=True,
    maintainer='ddl_ros developers',
    maintainer_email='ddl-ros@example.com',
    description='Metric depth from rectified stereo with DDL-Net.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'ddl-demo = ddl_core.demo:main',
            'ddl-train = ddl_core.training.cli:main',
            'ddl-export = ddl_core.export_cli:main',
            'ddl-eval = ddl_core.eval_cli:main',
            'stereo_depth_node = ddl_ros.node_main:main',
            'stereo_depth_lifecycle_node = ddl_ros.node_main:main_lifecycle',
            'ddl-bag = ddl_ros.bag_cli:main',
            'ddl-adapt = ddl_ros.adapt_cli:main',
            'ddl-ros = ddl_ros.ros_cli:main',
            'ddl-demo-bag = ddl_ros.demo:main',
        ],
    },
)
