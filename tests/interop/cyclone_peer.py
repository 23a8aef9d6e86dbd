"""A Cyclone DDS peer with ROS 2 type names, for taut's interop tests.

    cyclone_peer.py read-cable-state TOPIC COUNT TIMEOUT_S
        prints COUNT JSON lines {"name": [...], "position": [...], "effort": [...]}
        received on ROS topic TOPIC (sensor_msgs/msg/JointState)
    cyclone_peer.py write-target X Y Z SECONDS
        publishes geometry_msgs/msg/PoseStamped on /ee_target at 10 Hz

Runs only inside the private network namespace the test creates.
"""
import json
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, sequence, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header
    pose: Pose


# ROS 2 peers speak XCDR1.
XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)


def ros_topic(name):
    return "rt" + name


def read_cable_state(topic, count, timeout):
    dp = DomainParticipant(0)
    t = Topic(dp, ros_topic(topic), JointState)
    reader = DataReader(dp, t, qos=Qos(Policy.Reliability.BestEffort, XCDR1))
    got = 0
    deadline = time.time() + timeout
    while got < count and time.time() < deadline:
        for s in reader.take(N=16):
            if not hasattr(s, "position"):
                continue  # a writer went away: no data
            print(json.dumps({"name": list(s.name), "position": list(s.position), "effort": list(s.effort)}), flush=True)
            got += 1
        time.sleep(0.01)
    return 0 if got >= count else 1


def write_target(x, y, z, seconds):
    dp = DomainParticipant(0)
    t = Topic(dp, ros_topic("/ee_target"), PoseStamped)
    writer = DataWriter(dp, t, qos=Qos(Policy.Reliability.Reliable(0), Policy.Durability.Volatile, XCDR1))
    end = time.time() + seconds
    while time.time() < end:
        now = time.time()
        msg = PoseStamped(
            Header(Time(int(now), int((now % 1) * 1e9)), "world"),
            Pose(Point(x, y, z), Quaternion(0.0, 0.0, 0.0, 1.0)),
        )
        writer.write(msg)
        time.sleep(0.1)
    return 0


if __name__ == "__main__":
    mode = sys.argv[1]
    if mode == "read-cable-state":
        sys.exit(read_cable_state(sys.argv[2], int(sys.argv[3]), float(sys.argv[4])))
    if mode == "write-target":
        sys.exit(write_target(float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5])))
    sys.exit(f"unknown mode {mode}")
