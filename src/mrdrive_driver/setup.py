"""ament_python package: the rig driver (device side + one generic lifecycle node)."""
from setuptools import find_packages, setup

PACKAGE = "mrdrive_driver"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="mrdrive developers",
    maintainer_email="mrdrive@example.com",
    description="The rig driver of mrdrive: a ROS-free device side (backend protocol, "
    "command gate, lockstep/realtime pacers) and one generic lifecycle driver node; "
    "no simulator needed.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"driver = {PACKAGE}.driver_node:main",
        ],
    },
)
