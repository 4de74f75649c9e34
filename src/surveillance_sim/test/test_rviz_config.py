"""The RViz2 configuration in the repository: valid YAML naming only the suite's topics."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from surveillance_msgs_py import topics
from surveillance_sim.harness.processes import share_file

SOURCE = Path(__file__).resolve().parents[1] / "rviz" / "surveillance.rviz"
#: Every topic a node of the suite publishes, as RViz names them (absolute).
PUBLISHED = {f"/{t}" if not t.startswith("/") else t for t in (*topics.ALL_TOPICS, topics.MARKERS)}


def _topics(node: Any) -> list[str]:
    """Every ``Topic: {Value: ...}`` of a display, anywhere in the configuration."""
    found = []
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ("Topic", "Update Topic") and isinstance(value, dict):
                found.append(value["Value"])
            else:
                found += _topics(value)
    elif isinstance(node, list):
        for item in node:
            found += _topics(item)
    return found


def test_the_rviz_config_parses_and_names_only_topics_the_suite_publishes() -> None:
    config = yaml.safe_load(SOURCE.read_text())
    manager = config["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "map"
    named = _topics(config)
    assert set(named) <= PUBLISHED, set(named) - PUBLISHED
    # it shows the map, both beliefs, the poses and the markers
    shown = set(named)
    for topic in (
        topics.MAP,
        topics.BELIEF_EXACT,
        topics.BELIEF_ABSTRACT,
        topics.AGENT_POSE,
        topics.MARKERS,
    ):
        assert f"/{topic}" in shown
    classes = {d["Class"] for d in manager["Displays"]}
    assert {"rviz_default_plugins/Map", "rviz_default_plugins/MarkerArray"} <= classes


def test_the_rviz_config_is_installed_where_the_readme_says() -> None:
    installed = share_file("surveillance_sim", "rviz", "surveillance.rviz")
    assert installed.read_text() == SOURCE.read_text()
