"""ament_python package: the rig driver (device interface, the UDP link); no simulator needed."""
from setuptools import find_packages, setup

PACKAGE = "mrdrive_driver"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="mrdrive developers",
    maintainer_email="mrdrive@example.com",
    description="The rig driver: device backends (RigBackend) and the UDP link to a "
    "rig's DAQ (docs/rig-protocol.md).",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
