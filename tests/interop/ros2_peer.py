"""A ROS 2 Jazzy node (rclpy over rmw_fastrtps_cpp) that looks at taut as
ROS 2's own tools do, for tests/tests/ros2_tools.rs.

    ros2_peer.py watch SECONDS
        listens for SECONDS, then prints one JSON document: "nodes" (the
        graph: /ns/name), "topics" ({name: [types]}) and "rosout" (every
        rcl_interfaces/msg/Log line: name, level, msg)

    ros2_peer.py set NODE NAME=JSON...
        sets each parameter of NODE (/ns/name) through its set_parameters
        service, one request each, then reads them back with get_parameters;
        prints {"results": [{"name", "successful", "reason"}], "values":
        {name: value}, "events": [{"node", "changed": {name: value}}]} with
        the /parameter_events seen meanwhile

    ros2_peer.py endpoints SECONDS
        listens for SECONDS, then prints {"endpoints": {topic: {"pub": [...],
        "sub": [...]}}}: every publisher and subscription on the graph with
        its node (/ns/name), type, reliability and durability (DDS discovery
        carries no history depth)

    ros2_peer.py scene SECONDS
        prints {"markers": [{"ns", "id", "type", "frame", "points", "colors",
        "text"}] of the last /robot_markers, "marker_arrays": N, "links":
        the link names of /robot_description's URDF, "continuous_joints":
        its continuous joints' names, and "joint_states": {"messages": N,
        "last": {name: position}} of /joint_states, as
        robot_state_publisher would take them}

    ros2_peer.py lifecycle NODE TOPIC
        walks managed node NODE (/ns/name) through its lifecycle services as
        a lifecycle manager does, counting the sensor_msgs/JointState
        messages on TOPIC in each state; prints {"steps": [{"ask", "success",
        "state", "messages"}], "available": {state: [transition ids]},
        "graph": N, "states": N, "events": [[transition id, start, goal]]}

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
        lambda m: lines.append({"name": m.name, "level": m.level, "msg": m.msg,
                                "stamp": m.stamp.sec + m.stamp.nanosec * 1e-9}), qos)
    end = time.time() + seconds
    while time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    nodes = sorted(
        (ns.rstrip("/") + "/" + name) for name, ns in node.get_node_names_and_namespaces())
    topics = {name: types for name, types in node.get_topic_names_and_types()}
    print(json.dumps({"nodes": nodes, "topics": topics, "rosout": lines}), flush=True)
    return 0


def endpoints(node, seconds):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    end = time.time() + seconds
    while time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.05)

    def entry(info):
        q = info.qos_profile
        return {"node": info.node_namespace.rstrip("/") + "/" + info.node_name,
                "type": info.topic_type,
                "reliable": q.reliability == ReliabilityPolicy.RELIABLE,
                "transient_local": q.durability == DurabilityPolicy.TRANSIENT_LOCAL}

    out = {}
    for name, _ in node.get_topic_names_and_types():
        out[name] = {"pub": [entry(i) for i in node.get_publishers_info_by_topic(name)],
                     "sub": [entry(i) for i in node.get_subscriptions_info_by_topic(name)]}
    print(json.dumps({"endpoints": out}), flush=True)
    return 0


def param_value(v):
    from rcl_interfaces.msg import ParameterType, ParameterValue
    p = ParameterValue()
    if isinstance(v, bool):
        p.type, p.bool_value = ParameterType.PARAMETER_BOOL, v
    elif isinstance(v, int):
        p.type, p.integer_value = ParameterType.PARAMETER_INTEGER, v
    elif isinstance(v, float):
        p.type, p.double_value = ParameterType.PARAMETER_DOUBLE, v
    elif isinstance(v, str):
        p.type, p.string_value = ParameterType.PARAMETER_STRING, v
    elif all(isinstance(x, float) for x in v):
        p.type, p.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, v
    else:
        raise ValueError(f"no parameter type for {v!r}")
    return p


def plain(p):
    from rclpy.parameter import parameter_value_to_python
    return parameter_value_to_python(p)


def call(node, client, request):
    if not client.wait_for_service(timeout_sec=10.0):
        raise RuntimeError(f"{client.srv_name}: no service")
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
    if future.result() is None:
        raise RuntimeError(f"{client.srv_name}: no answer")
    return future.result()


def set_params(node, target, assignments):
    from rcl_interfaces.msg import Parameter, ParameterEvent
    from rcl_interfaces.srv import GetParameters, SetParameters
    events = []

    def heard(m):
        if m.node == target:
            events.append({"node": m.node, "changed": {p.name: plain(p.value) for p in m.changed_parameters}})

    node.create_subscription(ParameterEvent, "/parameter_events", heard, 100)
    setter = node.create_client(SetParameters, f"{target}/set_parameters")
    getter = node.create_client(GetParameters, f"{target}/get_parameters")
    results, names = [], []
    for a in assignments:
        name, text = a.split("=", 1)
        names.append(name)
        r = call(node, setter, SetParameters.Request(parameters=[Parameter(name=name, value=param_value(json.loads(text)))]))
        results.append({"name": name, "successful": r.results[0].successful, "reason": r.results[0].reason})
    got = call(node, getter, GetParameters.Request(names=sorted(set(names))))
    values = {n: plain(v) for n, v in zip(sorted(set(names)), got.values)}
    end = time.time() + 1.0
    while time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({"results": results, "values": values, "events": events}), flush=True)
    return 0


def scene(node, seconds):
    import xml.etree.ElementTree as ET
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray
    from sensor_msgs.msg import JointState
    got = {"arrays": 0, "last": None, "urdf": None, "joints": 0, "positions": {}}

    def joints(m):
        got["joints"] += 1
        got["positions"].update(zip(m.name, m.position))

    def markers(m):
        got["arrays"] += 1
        got["last"] = m

    def description(m):
        got["urdf"] = m.data

    node.create_subscription(MarkerArray, "/robot_markers", markers, 10)
    # robot_state_publisher's subscription: the default QoS, depth 10.
    node.create_subscription(JointState, "/joint_states", joints, 10)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(String, "/robot_description", description, latched)
    end = time.time() + seconds
    while time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    out = {"marker_arrays": got["arrays"], "markers": [], "links": [],
           "continuous_joints": [],
           "joint_states": {"messages": got["joints"], "last": got["positions"]}}
    if got["last"] is not None:
        for m in got["last"].markers:
            out["markers"].append({
                "ns": m.ns, "id": m.id, "type": m.type, "frame": m.header.frame_id,
                "points": [[p.x, p.y, p.z] for p in m.points],
                "colors": [[c.r, c.g, c.b, c.a] for c in m.colors],
                "text": m.text,
            })
    if got["urdf"] is not None:
        urdf = ET.fromstring(got["urdf"])
        out["links"] = [l.get("name") for l in urdf.iter("link")]
        out["continuous_joints"] = [
            j.get("name") for j in urdf.iter("joint") if j.get("type") == "continuous"]
    print(json.dumps(out), flush=True)
    return 0


def lifecycle(node, target, topic):
    from lifecycle_msgs.msg import Transition, TransitionEvent
    from lifecycle_msgs.srv import (ChangeState, GetAvailableStates,
                                    GetAvailableTransitions, GetState)
    from sensor_msgs.msg import JointState
    counted = {"n": 0}
    events = []
    node.create_subscription(JointState, topic, lambda m: counted.__setitem__("n", counted["n"] + 1),
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    node.create_subscription(TransitionEvent, target + "/transition_event",
                             lambda e: events.append([e.transition.id, e.start_state.id,
                                                      e.goal_state.id]), 10)
    clients = {
        "change": node.create_client(ChangeState, target + "/change_state"),
        "get": node.create_client(GetState, target + "/get_state"),
        "states": node.create_client(GetAvailableStates, target + "/get_available_states"),
        "transitions": node.create_client(GetAvailableTransitions,
                                          target + "/get_available_transitions"),
        "graph": node.create_client(GetAvailableTransitions, target + "/get_transition_graph"),
    }
    for c in clients.values():
        if not c.wait_for_service(timeout_sec=10.0):
            print(json.dumps({"error": "no service " + c.srv_name}), flush=True)
            return 1

    def spin(seconds):
        end = time.time() + seconds
        while time.time() < end:
            rclpy.spin_once(node, timeout_sec=0.02)

    def srv(name, request):
        return call(node, clients[name], request)

    def state():
        return srv("get", GetState.Request()).current_state.id

    out = {"steps": [], "available": {}}
    spin(1.5)
    out["steps"].append({"ask": "start", "success": True, "state": state(),
                         "messages": counted["n"], "at": time.time()})
    out["available"][str(state())] = [
        t.transition.id for t in srv("transitions", GetAvailableTransitions.Request())
        .available_transitions]
    for ask in [Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_CONFIGURE,
                Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_DEACTIVATE,
                Transition.TRANSITION_CLEANUP, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN]:
        counted["n"] = 0
        # When it was asked (unix time): a device's log is read against it.
        at = time.time()
        r = srv("change", ChangeState.Request(transition=Transition(id=ask)))
        spin(1.0)
        s = state()
        out["steps"].append({"ask": ask, "success": r.success, "state": s,
                             "messages": counted["n"], "at": at})
        out["available"].setdefault(str(s), [
            t.transition.id for t in srv("transitions", GetAvailableTransitions.Request())
            .available_transitions])
    out["graph"] = len(srv("graph", GetAvailableTransitions.Request()).available_transitions)
    out["states"] = len(srv("states", GetAvailableStates.Request()).available_states)
    spin(0.5)
    out["events"] = events
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    rclpy.init()
    peer = rclpy.create_node("taut_peer")
    mode = sys.argv[1]
    if mode == "watch":
        code = watch(peer, float(sys.argv[2]))
    elif mode == "endpoints":
        code = endpoints(peer, float(sys.argv[2]))
    elif mode == "scene":
        code = scene(peer, float(sys.argv[2]))
    elif mode == "lifecycle":
        code = lifecycle(peer, sys.argv[2], sys.argv[3])
    elif mode == "set":
        code = set_params(peer, sys.argv[2], sys.argv[3:])
    else:
        code = f"unknown mode {mode}"
    peer.destroy_node()
    rclpy.shutdown()
    sys.exit(code)
