"""ament_python package: the headless surveillance simulator."""

from setuptools import find_packages, setup

PACKAGE = "surveillance_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/rviz", ["rviz/surveillance.rviz"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Headless surveillance simulator with line-of-sight sensing.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "sim_node = surveillance_sim.nodes.sim_node:main",
            "team_sim_node = surveillance_sim.nodes.team_sim_node:main",
            "recorder_node = surveillance_sim.nodes.recorder_node:main",
            "player_node = surveillance_sim.nodes.player_node:main",
            "foxglove_view = surveillance_sim.nodes.foxglove_view:main",
            "report = surveillance_sim.report.cli:main",
            "recover_bag = surveillance_sim.recording.recovery:main",
            "simulate = surveillance_sim.simulator.campaign:main",
            "standin_autopilot = surveillance_sim.autopilot.standin:main",
        ],
    },
)
