"""A ROS 2 Jazzy node (rclpy over rmw_fastrtps_cpp) that looks at taut as
ROS 2's own tools do, for tests/tests/ros2_tools.rs.

    ros2_peer.py watch SECONDS
        listens for SECONDS, then prints one JSON document: "nodes" (the
        graph: /ns/name), "topics" ({name: [types]}) and "rosout" (every
        rcl_interfaces/msg/Log line: name, level, msg)

Runs only inside the private network namespace the test creates.
"""
import json
import sys
import time

import rclpy
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def watch(node, seconds):
    lines = []
    # rcl's /rosout QoS: a late subscriber still gets what was logged.
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(
        Log, "/rosout",
        lambda m: lines.append({"name": m.name, "level": m.level, "msg": m.msg}), qos)
    end = time.time() + seconds
    while time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    nodes = sorted(
        (ns.rstrip("/") + "/" + name) for name, ns in node.get_node_names_and_namespaces())
    topics = {name: types for name, types in node.get_topic_names_and_types()}
    print(json.dumps({"nodes": nodes, "topics": topics, "rosout": lines}), flush=True)
    return 0


if __name__ == "__main__":
    rclpy.init()
    peer = rclpy.create_node("taut_peer")
    mode = sys.argv[1]
    if mode == "watch":
        code = watch(peer, float(sys.argv[2]))
    else:
        code = f"unknown mode {mode}"
    peer.destroy_node()
    rclpy.shutdown()
    sys.exit(code)
