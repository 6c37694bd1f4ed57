"""ament_python package: the ROS-free core of mrdrive (no rclpy anywhere).

Sub-packages are the stages of the pipeline: rigs (data) -> model -> plant ->
io (the output schema, MCAP) -> control -> analysis -> optimal -> experiments.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "mrdrive_core"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["rigs/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/rigs", glob(f"{PACKAGE}/rigs/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="mrdrive developers",
    maintainer_email="mrdrive@example.com",
    description="ROS-free physics and numerics of the mrdrive rig emulator: rig files, "
    "hybrid and FEM models, plant, output schema and MCAP I/O, control laws, "
    "analysis and experiments.",
    license="Apache-2.0",
)
