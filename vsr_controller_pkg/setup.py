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
PACKAGE = "vsr_controller_pkg"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob.glob("config/*.yaml"))),
    ],
    install_requires=["numpy>=1.26", "vsr_sim_pkg"],
    extras_require={
        "plots": ["matplotlib>=3.8"],  # the static characterization's figures
        "ros": ROS,  # the controller nodes
    },
    zip_safe=False,
    description="Neural controllers with synaptic pruning, and controller nodes.",
    license="MIT",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "central_controller_node = vsr_controller_pkg.central_controller_node:main",
            "voxel_controller_node = vsr_controller_pkg.voxel_controller_node:main",
            "voxel_controller_host = vsr_controller_pkg.voxel_controller_node:host_main",
        ]
    },
)
