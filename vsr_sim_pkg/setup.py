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
PACKAGE = "vsr_sim_pkg"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    # the vsr_interfaces message definitions (vsr_sim_pkg/msg links to vsr_interfaces/msg): the
    # bag writer registers them without ROS
    package_data={PACKAGE: ["msg/*.msg"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob.glob("config/*.yaml"))),
    ],
    # The simulator itself needs numpy and numba only (llvmlite: numba's own code generator, for
    # one intrinsic); bags (--record) need rosbags.
    install_requires=[
        "numpy>=1.26",
        "numba>=0.60",
        "llvmlite>=0.43",
        "rosbags>=0.11",
        "mcap>=1.1",
        "zstandard>=0.21",
        "pyyaml>=6.0",
    ],
    extras_require={
        # vsr_sim_pkg.render: frames (matplotlib), gif (imageio, pillow), mp4 (imageio-ffmpeg)
        "video": ["matplotlib>=3.8", "imageio>=2.31", "imageio-ffmpeg>=0.5", "pillow>=10.0"],
        "ros": ROS,  # the simulator node
        "gym": ["gymnasium>=1.0"],  # vsr_sim_pkg.envs: VsrLocomotion-v0
    },
    zip_safe=False,
    description=(
        "2D voxel-based soft robot simulator (batched, numba) and its ROS 2 simulator node."
    ),
    license="MIT",
    python_requires=">=3.11",
    entry_points={"console_scripts": ["sim_node = vsr_sim_pkg.sim_node:main"]},
)
