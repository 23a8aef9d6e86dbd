"""A tf2-style listener on Cyclone DDS (PyPI has no tf2_msgs wheel for rclpy):
it subscribes to /tf and /tf_static with tf2_ros's own QoS, so a best-effort
or volatile-static writer is not heard, as by a real tf2 listener.

    tf_listener.py SECONDS
        prints one JSON document: {"static": [transform...],
        "dynamic": {"parent>child": {"count": N, "last": transform}}}
        where transform = {"parent", "child", "t": [x, y, z], "q": [x, y, z, w]}

Runs only inside the private network namespace the test creates.
"""
import json
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, sequence
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from cyclone_peer import XCDR1, Header, Quaternion


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped]


def as_dict(t):
    v, q = t.transform.translation, t.transform.rotation
    return {
        "parent": t.header.frame_id,
        "child": t.child_frame_id,
        "stamp": t.header.stamp.sec + t.header.stamp.nanosec * 1e-9,
        "t": [v.x, v.y, v.z],
        "q": [q.x, q.y, q.z, q.w],
    }


def main(seconds):
    dp = DomainParticipant(0)
    # tf2_ros: DynamicListenerQoS and StaticListenerQoS.
    dynamic = DataReader(
        dp,
        Topic(dp, "rt/tf", TFMessage),
        qos=Qos(Policy.Reliability.Reliable(0), Policy.Durability.Volatile,
                Policy.History.KeepLast(100), XCDR1),
    )
    static = DataReader(
        dp,
        Topic(dp, "rt/tf_static", TFMessage),
        qos=Qos(Policy.Reliability.Reliable(0), Policy.Durability.TransientLocal,
                Policy.History.KeepLast(100), XCDR1),
    )
    fixed, moving = {}, {}
    end = time.time() + seconds
    while time.time() < end:
        # Skip the notices of writers that went away (no data).
        for m in static.take(N=64):
            for t in getattr(m, "transforms", []):
                d = as_dict(t)
                fixed[(d["parent"], d["child"])] = d
        for m in dynamic.take(N=256):
            for t in getattr(m, "transforms", []):
                d = as_dict(t)
                e = moving.setdefault(f'{d["parent"]}>{d["child"]}', {"count": 0})
                e["count"] += 1
                e["last"] = d
        time.sleep(0.01)
    print(json.dumps({"static": list(fixed.values()), "dynamic": moving}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(float(sys.argv[1])))
