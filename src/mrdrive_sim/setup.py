"""ament_python package: the simulated rig (plant node), recorder and replayer."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "mrdrive_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["rigs/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/rigs", glob(f"{PACKAGE}/rigs/*.yaml")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="mrdrive developers",
    maintainer_email="mrdrive@example.com",
    description="Emulated drive-train test rig with MR rotary dampers: plant node, "
    "MCAP recorder and replayer on a ROS-free physics core.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"plant = {PACKAGE}.plant_node:main",
            f"recorder = {PACKAGE}.recorder_node:main",
            f"replayer = {PACKAGE}.replayer_node:main",
        ],
    },
)
