"""ament_python package: surveillance strategy synthesis and its nodes."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "surveillance_synth"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/worlds", sorted(glob(f"{PACKAGE}/worlds/*.yaml"))),
    ],
    package_data={PACKAGE: ["worlds/*.yaml"]},
    install_requires=["setuptools"],
    zip_safe=True,
    description="Surveillance strategy synthesis via belief abstraction (Bharadwaj et al.).",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "surveillance-synth = surveillance_synth.cli:main",
            "executor_node = surveillance_synth.nodes.executor_node:main",
            "synthesis_node = surveillance_synth.nodes.synthesis_node:main",
            "mavlink_bridge = surveillance_synth.nodes.mavlink_bridge:main",
        ],
    },
)
