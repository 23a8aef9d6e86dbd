"""An rclpy node (rmw_fastrtps_cpp) using taut_msgs as built from msgs/ by
rosidl (tests/tests/ros2_interfaces.rs), the way a lab's own ROS 2 code
would.

    ros2_taut_msgs.py move X Y Z DURATION
        echoes /base_1/cable_command (taut_msgs/msg/CableCommand) while it
        sends a taut_msgs/action/MoveTo goal to /move_to and waits for the
        result; prints {"commands": N, "names": [...], "sequences_increase",
        "tensions": [min, max], "accepted", "feedback": N, "result": {...}}
    ros2_taut_msgs.py follow CANCEL_AFTER
        sends a taut_msgs/action/FollowPath goal with a NaN pose (refused:
        its result), then a 20 cm L at 5 cm/s, reads its feedback, cancels it
        CANCEL_AFTER seconds after acceptance and waits for its result; reads
        the latched /ee_path (nav_msgs/Path); prints {"refused": {...},
        "accepted", "feedback": N, "last_feedback": {...}, "cancel_code",
        "status", "result": {...}, "ee_path": N}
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
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import Pose
from nav_msgs.msg import Path
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from taut_msgs.action import Calibrate, FollowPath, MoveTo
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


def pose(x, y, z):
    p = Pose()
    p.position.x, p.position.y, p.position.z = x, y, z
    p.orientation.w = 1.0
    return p


def follow(node, cancel_after):
    paths = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(Path, "/ee_path", paths.append, latched)
    client = ActionClient(node, FollowPath, "/follow_path")
    if not client.wait_for_server(timeout_sec=10.0):
        print(json.dumps({"error": "no /follow_path server"}))
        return 1
    out = {}
    bad = FollowPath.Goal(frame_id="world", poses=[pose(0.0, 0.0, 0.5), pose(float("nan"), 0.0, 0.5)])
    handle = wait(node, client.send_goal_async(bad), 10.0)
    if handle and handle.accepted:
        r = wait(node, handle.get_result_async(), 10.0)
        if r is not None:
            out["refused"] = {"status": r.status, "success": r.result.success,
                              "result": r.result.result, "message": r.result.message}
    goal = FollowPath.Goal(frame_id="world", margin=0.2, speed=0.05,
                           poses=[pose(0.0, 0.0, 0.5), pose(0.1, 0.0, 0.5), pose(0.1, 0.1, 0.5)])
    feedback = []
    handle = wait(node, client.send_goal_async(goal, feedback_callback=feedback.append), 10.0)
    out["accepted"] = bool(handle and handle.accepted)
    if not out["accepted"]:
        print(json.dumps(out), flush=True)
        return 1
    accepted = time.time()
    while time.time() < accepted + cancel_after:
        rclpy.spin_once(node, timeout_sec=0.05)
    cancel = wait(node, handle.cancel_goal_async(), 10.0)
    out["cancel_code"] = cancel.return_code if cancel is not None else None
    r = wait(node, handle.get_result_async(), 30.0)
    if r is not None:
        out["status"] = r.status
        out["canceled"] = r.status == GoalStatus.STATUS_CANCELED
        out["result"] = {"success": r.result.success, "result": r.result.result,
                         "message": r.result.message, "duration": r.result.duration,
                         "min_margin": r.result.min_margin}
    end = time.time() + 2.0
    while not paths and time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    out["feedback"] = len(feedback)
    if feedback:
        f = feedback[-1].feedback
        out["last_feedback"] = {"time": f.time, "pose_index": f.pose_index,
                                "min_margin": f.min_margin, "tracking_error": f.tracking_error}
    out["ee_path"] = len(paths[-1].poses) if paths else 0
    out["ee_path_frame"] = paths[-1].header.frame_id if paths else ""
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
    elif mode == "follow":
        code = follow(peer, float(sys.argv[2]))
    elif mode == "calibrate":
        code = calibrate(peer, sys.argv[2])
    else:
        code = f"unknown mode {mode}"
    peer.destroy_node()
    rclpy.shutdown()
    sys.exit(code)
