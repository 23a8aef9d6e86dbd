"""A ROS 2 Jazzy node (rclpy) publishing std_msgs/String on /chatter,
"hello N" every 50 ms for SECONDS: a writer of a type taut does not know,
whose node offers its definition through the type description service.

Usage: ros2_talker.py SECONDS"""

import sys
import time

import rclpy
from std_msgs.msg import String

rclpy.init()
node = rclpy.create_node("talker")
pub = node.create_publisher(String, "/chatter", 10)
end = time.time() + float(sys.argv[1])
i = 0
while time.time() < end:
    pub.publish(String(data=f"hello {i}"))
    i += 1
    rclpy.spin_once(node, timeout_sec=0.05)
node.destroy_node()
rclpy.shutdown()
