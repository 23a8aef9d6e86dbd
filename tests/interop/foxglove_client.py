"""A Foxglove WebSocket client (subprotocol foxglove.sdk.v1, the Foxglove WebSocket protocol, with the
`websockets` library) for `taut foxglove`: what the Foxglove app does.

    foxglove_client.py URL SECONDS TOPIC...
        connects, reads serverInfo and the advertised channels, subscribes to
        TOPIC..., and decodes each binary messageData frame (opcode 1,
        subscription id u32, log time u64, CDR) with the channel's ros2msg
        schema (mcap_ros2's decoder); prints {"server": name, "channels":
        {topic: {"encoding", "schemaName", "schemaEncoding"}}, "messages":
        {topic: {"count", "last": {...fields}}}}

Runs only inside the private network namespace the test creates.
"""
import asyncio
import json
import struct
import sys
import time

import websockets
from mcap_ros2._dynamic import generate_dynamic


def plain(msg):
    """A decoded message's top-level fields as JSON-able values."""
    out = {}
    for k in msg.__slots__:
        v = getattr(msg, k)
        if isinstance(v, (int, float, str, bool)):
            out[k] = v
        elif isinstance(v, (list, tuple)) and all(isinstance(x, (int, float, str)) for x in v):
            out[k] = list(v)
    return out


async def main(url, seconds, topics):
    channels, decoders, by_sub, messages = {}, {}, {}, {}
    server = None
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        subscribed = False
        next_id = 1
        end = time.time() + seconds
        while time.time() < end:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=0.2)
            except asyncio.TimeoutError:
                frame = None
            if isinstance(frame, str):
                m = json.loads(frame)
                if m["op"] == "serverInfo":
                    server = m["name"]
                elif m["op"] == "advertise":
                    for c in m["channels"]:
                        channels[c["topic"]] = c
            elif isinstance(frame, bytes) and frame[0] == 1:
                sub, _log_time = struct.unpack_from("<IQ", frame, 1)
                topic = by_sub[sub]
                e = messages.setdefault(topic, {"count": 0})
                e["count"] += 1
                e["last"] = plain(decoders[topic](frame[13:]))
            if not subscribed and all(t in channels for t in topics):
                subs = []
                for t in topics:
                    c = channels[t]
                    decoders[t] = generate_dynamic(c["schemaName"], c["schema"])[c["schemaName"]]
                    by_sub[next_id] = t
                    subs.append({"id": next_id, "channelId": c["id"]})
                    next_id += 1
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                subscribed = True
    print(json.dumps({
        "server": server,
        "channels": {t: {k: c[k] for k in ("encoding", "schemaName", "schemaEncoding")} for t, c in channels.items()},
        "messages": messages,
    }), flush=True)
    return 0 if subscribed else 1


if __name__ == "__main__":
    sys.exit(asyncio.run(main(sys.argv[1], float(sys.argv[2]), sys.argv[3:])))
