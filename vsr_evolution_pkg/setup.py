"""Build script: an ament_python package that colcon and pip both install.

The data files register the package in the ament index and install its manifest, which is
what ``ros2 run`` / ``vsr ros run`` resolve against.
"""

import glob

from setuptools import find_packages, setup

ROS = [
    "ros-jazzy-rclpy[fastrtps]>=7.1",
    "ros-jazzy-common-interfaces>=5.3",
    "ros-jazzy-std-srvs>=5.3",
]
PACKAGE = "vsr_evolution_pkg"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob.glob("config/*.yaml"))),
        (f"share/{PACKAGE}/launch", sorted(glob.glob("launch/*.launch.yaml"))),
    ],
    install_requires=[
        "vsr_sim_pkg",
        "vsr_controller_pkg[plots]",
        "numpy>=1.26",
        "scipy>=1.11",
        "matplotlib>=3.8",
        "pyyaml>=6.0",
        "tqdm>=4.66",
        "rosbags>=0.11",
        "mcap>=1.1",
    ],
    extras_require={
        "dask": ["dask>=2024.1", "distributed>=2024.1"],  # vsr campaign --executor dask
        "slurm": ["dask>=2024.1", "distributed>=2024.1", "dask-jobqueue>=0.8"],  # SLURMCluster
        "video": ["vsr_sim_pkg[video]"],  # vsr render --out *.gif / *.mp4
        "ros": ROS,  # the graph: vsr episode --backend ros, vsr ros, the evolution node
        "gym": ["vsr_sim_pkg[gym]"],  # the Gymnasium environments
        "test": [
            "pytest>=8.0",
            "pytest-xdist>=3.5",
            "hypothesis>=6.100",
            "psutil>=5.9",
            "mcap-ros2-support>=0.5",
            "cma>=3.3",
        ],
    },
    zip_safe=False,
    description="Evolution strategy, experiments, analysis, bags, the vsr CLI.",
    license="MIT",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "vsr = vsr_evolution_pkg.cli:console_main",
            "evolution_node = vsr_evolution_pkg.graph.evolution_node:main",
        ]
    },
)
