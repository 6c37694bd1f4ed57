"""ament_python package: excitation estimator and MR damper controller nodes."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "mrdrive_controller"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="mrdrive developers",
    maintainer_email="mrdrive@example.com",
    description="Slip-based excitation estimator and semi-active/passive MR damper "
    "controller (paper eqs. 9 and 10) on mrdrive_core.control; no simulator needed.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"estimator = {PACKAGE}.estimator_node:main",
            f"controller = {PACKAGE}.controller_node:main",
            f"estimator_controller = {PACKAGE}.estimator_controller:main",
        ],
    },
)
