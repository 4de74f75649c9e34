"""Who publishes on a remapped topic: the graph is asked once-remapped names (graph.py).

rclpy remaps the topic names its graph queries are given; a watch that remapped them
first followed chained rules one step too far (``-r w:=a -r a:=b``: asked for ``/b``, the
node's topic being ``/a``), named a stranger on ``/b`` as a rival of the node's own
executor and missed the real publisher on ``/a``. Real DDS, the test's own domain.
"""

from __future__ import annotations

from std_msgs.msg import Empty

from ros_harness import TopicProbe
from surveillance_msgs_py.graph import PublisherWatch
from surveillance_msgs_py.sources import PublisherNames


def test_a_watch_on_chained_remaps_asks_for_the_nodes_own_topic(ros_domain: int) -> None:
    probe = TopicProbe(ros_domain, name="graph_probe")
    try:
        rclpy = probe._rclpy
        watcher = rclpy.create_node(
            "watcher", context=probe.context, cli_args=["--ros-args", "-r", "w:=a", "-r", "a:=b"]
        )
        executor = rclpy.create_node("executor", context=probe.context)
        stranger = rclpy.create_node("stranger", context=probe.context)
        executor.create_publisher(Empty, "/a", 10)
        stranger.create_publisher(Empty, "/b", 10)
        watch = PublisherWatch(watcher, ["w"], ["executor"])
        names = PublisherNames(watcher, ["w"])
        assert watch.topics == ["/a"]  # the watcher's own topic, as its messages name it

        def seen() -> bool:
            infos = watcher.get_publishers_info_by_topic("w")
            return {i.node_name for i in infos} == {"executor"}

        probe.wait_for(seen, 60.0, what="the executor's publisher on /a in the graph")
        assert watch.others(fresh=True) == [] and not watch.unnamed
        names.refresh()
        assert sorted(set(names._names.values())) == ["/executor"]
        rival = rclpy.create_node("rival", context=probe.context)
        rival.create_publisher(Empty, "/a", 10)
        probe.wait_for(lambda: watch.others(fresh=True) == ["/rival"], 60.0, what="the rival on /a")
        for node in (watcher, executor, stranger, rival):
            node.destroy_node()
    finally:
        probe.close()
