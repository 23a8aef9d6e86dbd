"""Independent readers and writers of rosbag2/mcap bags for taut's tests.

  bag_tool.py read-mcap FILE.mcap [--max-per-topic N]
      PyPI mcap + mcap-ros2-support, decoding with the schemas embedded in
      the file. One JSON line per message, then a line {"counts": {...}}.
  bag_tool.py read-rosbags PATH [--max-per-topic N]
      PyPI rosbags' AnyReader on a bag directory or a bare .mcap (types
      from the bag's own definitions). Same output.
  bag_tool.py write-rosbags DIR N
      Writes a bag of N sensor_msgs/JointState and N geometry_msgs/PoseStamped
      messages with rosbags (standard Jazzy types, mcap storage) and prints
      each message's topic, log time and serialized bytes (hex).
  bag_tool.py bench-writer N SIZE
      The Python mcap writer on N messages of SIZE bytes, zstd chunks of
      1 MiB: prints {"messages_per_s": ...} (median of 3 runs).
  bag_tool.py bench-reader FILE.mcap RUNS
      The Python mcap reader iterating every message of FILE in log-time
      order (the raw bytes, not decoded): prints {"seconds": [...],
      "messages": N}, one time per run.

Each message line: {"topic", "log", "pub", "value"} with value the decoded
message as plain JSON (field names as in the .msg files).
"""

import dataclasses
import io
import json
import statistics
import sys
import time
from pathlib import Path


def plain(v):
    """Decoded message -> JSON-able value, whatever the reader's classes."""
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, (bytes, bytearray)):
        return list(v)
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    if dataclasses.is_dataclass(v):
        # rosbags keeps a message's constants as fields too; ROS 2 field
        # names are lower case and constants upper case.
        fields = [f.name for f in dataclasses.fields(v) if not f.name.isupper()]
    else:
        fields = getattr(v, "__slots__", None)
    if fields is None:
        fields = [k for k in vars(v) if not k.startswith("_")]
    return {k: plain(getattr(v, k)) for k in fields if not k.startswith("_")}


def emit(counts, limit, topic, log, pub, value):
    counts[topic] = counts.get(topic, 0) + 1
    if counts[topic] <= limit:
        print(json.dumps({"topic": topic, "log": log, "pub": pub, "value": value}))


def read_mcap(path, limit):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    decoders = {}
    counts = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[factory])
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            value = None
            if schema is not None and schema.encoding == "ros2msg" and schema.data:
                if schema.id not in decoders:
                    decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                value = plain(decoders[schema.id](message.data))
            emit(counts, limit, channel.topic, message.log_time, message.publish_time, value)
    print(json.dumps({"counts": counts}))


def read_rosbags(path, limit):
    from rosbags.highlevel import AnyReader

    counts = {}
    with AnyReader([Path(path)]) as reader:
        for conn, t, raw in reader.messages(connections=reader.connections):
            value = plain(reader.deserialize(raw, conn.msgtype))
            emit(counts, limit, conn.topic, t, t, value)
    print(json.dumps({"counts": counts}))


def write_rosbags(out, n):
    import numpy as np
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    JointState, PoseStamped = T["sensor_msgs/msg/JointState"], T["geometry_msgs/msg/PoseStamped"]
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Pose, Point, Quat = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    t0 = 1_765_000_000_000_000_000
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cj = w.add_connection("/rosbags/joints", JointState.__msgtype__, typestore=ts)
        cp = w.add_connection("/rosbags/pose", PoseStamped.__msgtype__, typestore=ts)
        for i in range(n):
            t = t0 + i * 10_000_000
            stamp = Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)
            js = JointState(
                header=Header(stamp=stamp, frame_id="base"),
                name=["j1", "j2"],
                position=np.array([0.1 * i, -0.2 * i]),
                velocity=np.array([], dtype=np.float64),
                effort=np.array([1.5, 2.5 + i]),
            )
            ps = PoseStamped(
                header=Header(stamp=stamp, frame_id="map"),
                pose=Pose(position=Point(x=i * 1.0, y=2.0, z=3.0), orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)),
            )
            for conn, msg in ((cj, js), (cp, ps)):
                raw = bytes(ts.serialize_cdr(msg, conn.msgtype))
                w.write(conn, t, raw)
                print(json.dumps({"topic": conn.topic, "log": t, "hex": raw.hex()}))


def bench_writer(n, size):
    from mcap.writer import CompressionType, Writer

    payload = bytes((i * 7) % 251 for i in range(size))
    rates = []
    for _ in range(3):
        out = io.BytesIO()
        w = Writer(out, chunk_size=1024 * 1024, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="bench")
        s = w.register_schema("std_msgs/msg/ByteMultiArray", "ros2msg", b"uint8[] data\n")
        c = w.register_channel("/bench", "cdr", s)
        start = time.perf_counter()
        for i in range(n):
            w.add_message(c, log_time=i, data=payload, publish_time=i, sequence=i)
        w.finish()
        rates.append(n / (time.perf_counter() - start))
    print(json.dumps({"messages_per_s": statistics.median(rates), "runs": rates}))


def bench_reader(path, runs):
    from mcap.reader import make_reader

    seconds, n = [], 0
    for _ in range(runs):
        with open(path, "rb") as f:
            start = time.perf_counter()
            n = sum(1 for _ in make_reader(f).iter_messages(log_time_order=True))
            seconds.append(time.perf_counter() - start)
    print(json.dumps({"seconds": seconds, "messages": n}))


def main(argv):
    cmd = argv[1]
    limit = int(argv[argv.index("--max-per-topic") + 1]) if "--max-per-topic" in argv else 1 << 62
    if cmd == "read-mcap":
        read_mcap(argv[2], limit)
    elif cmd == "read-rosbags":
        read_rosbags(argv[2], limit)
    elif cmd == "write-rosbags":
        write_rosbags(argv[2], int(argv[3]))
    elif cmd == "bench-writer":
        bench_writer(int(argv[2]), int(argv[3]))
    elif cmd == "bench-reader":
        bench_reader(argv[2], int(argv[3]))
    else:
        sys.exit(f"unknown command {cmd}")


if __name__ == "__main__":
    main(sys.argv)
