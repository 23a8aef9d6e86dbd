"""An rclpy node (rmw_fastrtps_cpp) using taut_msgs as built from msgs/ by
rosidl (tests/tests/ros2_interfaces.rs), the way a lab's own ROS 2 code
would.

    ros2_taut_msgs.py move X Y Z DURATION
        echoes /base_1/cable_command (taut_msgs/msg/CableCommand) while it
        sends a taut_msgs/action/MoveTo goal to /move_to and waits for the
        result; prints {"commands": N, "names": [...], "sequences_increase",
        "tensions": [min, max], "accepted", "feedback": N, "result": {...}}
    ros2_taut_msgs.py calibrate ACTION
        sends a taut_msgs/action/Calibrate goal (no acquisition) and prints
        its result with the nested taut_msgs/msg/CalibrationResult

Runs only inside the private network namespace the test creates.
"""
import json
import sys
import time

import rclpy
from rclpy.action import ActionClient
from taut_msgs.action import Calibrate, MoveTo
from taut_msgs.msg import CableCommand


def wait(node, future, timeout):
    end = time.time() + timeout
    while not future.done() and time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    return future.result() if future.done() else None


def move(node, x, y, z, duration):
    seen = []
    node.create_subscription(CableCommand, "/base_1/cable_command", seen.append, 100)
    client = ActionClient(node, MoveTo, "/move_to")
    if not client.wait_for_server(timeout_sec=10.0):
        print(json.dumps({"error": "no /move_to server"}))
        return 1
    goal = MoveTo.Goal()
    goal.target.position.x, goal.target.position.y, goal.target.position.z = x, y, z
    goal.target.orientation.w = 1.0
    goal.duration = duration
    feedback = []
    handle = wait(node, client.send_goal_async(goal, feedback_callback=feedback.append), 10.0)
    out = {"accepted": bool(handle and handle.accepted)}
    if out["accepted"]:
        result = wait(node, handle.get_result_async(), duration + 10.0)
        if result is not None:
            r = result.result
            out["result"] = {"success": r.success, "message": r.message, "position_error": r.position_error}
    sequences = [m.sequence for m in seen]
    tensions = [t for m in seen for t in m.target_tensions]
    out.update({
        "commands": len(seen),
        "names": list(seen[-1].names) if seen else [],
        "sequences_increase": all(b > a for a, b in zip(sequences, sequences[1:])),
        "tensions": [min(tensions), max(tensions)] if tensions else [],
        "feedback": len(feedback),
    })
    print(json.dumps(out), flush=True)
    return 0


def calibrate(node, name):
    client = ActionClient(node, Calibrate, name)
    if not client.wait_for_server(timeout_sec=10.0):
        print(json.dumps({"error": f"no {name} server"}))
        return 1
    goal = Calibrate.Goal(acquire=False, sensors="")
    handle = wait(node, client.send_goal_async(goal), 10.0)
    if not (handle and handle.accepted):
        print(json.dumps({"accepted": False}))
        return 1
    result = wait(node, handle.get_result_async(), 60.0)
    if result is None:
        print(json.dumps({"accepted": True, "error": "no result"}))
        return 1
    r = result.result
    print(json.dumps({
        "accepted": True, "success": r.success, "message": r.message,
        "method": r.result.method, "zeta0": list(r.result.zeta0),
        "samples_used": r.result.samples_used, "t0": r.result.header.stamp.sec + r.result.header.stamp.nanosec * 1e-9,
    }), flush=True)
    return 0


if __name__ == "__main__":
    rclpy.init()
    peer = rclpy.create_node("taut_msgs_user")
    mode = sys.argv[1]
    if mode == "move":
        code = move(peer, *map(float, sys.argv[2:6]))
    elif mode == "calibrate":
        code = calibrate(peer, sys.argv[2])
    else:
        code = f"unknown mode {mode}"
    peer.destroy_node()
    rclpy.shutdown()
    sys.exit(code)
