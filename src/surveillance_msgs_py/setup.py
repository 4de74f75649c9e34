"""ament_python package: the suite's message conventions over common_interfaces."""

from setuptools import find_packages, setup

PACKAGE = "surveillance_msgs_py"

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
    description="Topic names, QoS profiles and converters of the surveillance suite.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
)
