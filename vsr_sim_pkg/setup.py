"""Build script: an ament_python package that colcon and pip both install.

The data files register the package in the ament index and install its manifest, which is
what ``ros2 run`` / ``vsr ros run`` resolve against.
"""

from setuptools import find_packages, setup

PACKAGE = "vsr_sim_pkg"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=['numpy', 'numba'],
    zip_safe=False,
    description=(
        "2D voxel-based soft robot simulator (batched, numba) and its ROS 2 simulator node."
    ),
    license="MIT",
    python_requires=">=3.11",
    entry_points={"console_scripts": ["sim_node = vsr_sim_pkg.sim_node:main"]},
)
