"""ament_python package: start, supervise and stop the mrdrive node graph.

The process supervisor of the installed executables (``supervisor``), one
recorded run of the graph (``graph``), a matrix of runs, several at a time
on ROS domains of their own, with its signal handling (``matrix``), and the
claim of free ROS domain ids (``domains``).  No executables: a library of
`mrdrive run`, the benchmarks and the integration tests.
"""
from setuptools import find_packages, setup

PACKAGE = "mrdrive_launch"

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
    description="Launch-free start of the mrdrive node graph: supervisor, one run, a matrix "
    "of runs, ROS domain claims.",
    license="Apache-2.0",
)
