"""The rclpy side of test_jazzy_rclpy.py: one scenario per process (one RMW context each).

Run by jazzy_harness.Peer as

    python jazzy_peer.py SCENARIO ARGS.json RESULT.json WORK_DIR

with RMW_IMPLEMENTATION=rmw_fastrtps_cpp, a ROS_DOMAIN_ID of the test's own and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. A scenario creates its rclpy nodes and endpoints,
says so by creating WORK_DIR/ready, does its part (waiting on conditions, each with a timeout
that fails with a message), and returns what it observed as plain data (messages as dicts);
it writes RESULT.json ({"ok": true, "result": ...} or {"ok": false, "error": ...}). It judges
nothing of balancebot's: the test compares the observations with independently computed values.
A scenario that must run until the test says so waits for WORK_DIR/stop.

stdout and stderr are left to rclpy, rcl, rmw and Fast DDS: the harness fails the test on any
warning or error they print.
"""
import array
import json
import math
import pathlib
import sys
import time
import traceback

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data,
)

TIMEOUT_S = 45.0  # discovery and start-up on a loaded 2-core machine


def reliable(depth=100, transient_local=False):
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE,
    )


def best_effort(depth=100):
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


def plain(value):
    """A message (or field) as JSON-able data: dicts of fields, lists for sequences."""
    if hasattr(value, "get_fields_and_field_types"):
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if hasattr(value, "tolist"):  # numpy arrays (fixed-size fields)
        return value.tolist()
    if isinstance(value, (list, tuple, array.array)):
        return [plain(v) for v in value]
    if isinstance(value, bytes):
        return value.hex()
    return value


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def to_stamp(ns: int):
    from builtin_interfaces.msg import Time

    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class Peer:
    """The scenario's rclpy nodes, one executor, and condition waits."""

    def __init__(self, work_dir: pathlib.Path):
        self.work_dir = work_dir
        self.executor = SingleThreadedExecutor()
        self.nodes = []

    def node(self, name, **kwargs):
        node = rclpy.create_node(name, **kwargs)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def ready(self):
        (self.work_dir / "ready").write_text("ready\n")

    def announce_publishers(self, node, topics):
        """Once rclpy knows a publisher on each of `topics`, creates WORK_DIR/matched: for a test
        that must not start a node before this peer hears it (samples published once)."""
        self.spin_until(lambda: all(node.count_publishers(t) > 0 for t in topics),
                        what=f"publishers on {topics}")
        (self.work_dir / "matched").write_text("matched\n")

    def stop_requested(self) -> bool:
        return (self.work_dir / "stop").exists()

    def spin_until(self, predicate, timeout=TIMEOUT_S, what="the condition"):
        """Spins until `predicate()` is true; fails naming `what` after `timeout` seconds."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.02)

    def result_of(self, future, what, timeout=TIMEOUT_S):
        self.spin_until(future.done, timeout, what)
        if future.exception() is not None:
            raise RuntimeError(f"{what}: {future.exception()!r}")
        return future.result()

    def drain(self, collectors, quiet_s=0.3, timeout=30.0):
        """Takes what is still queued: spins until nothing came for `quiet_s`."""
        deadline = time.monotonic() + timeout
        count = -1
        while count != sum(len(c.messages) for c in collectors) and time.monotonic() < deadline:
            count = sum(len(c.messages) for c in collectors)
            quiet_until = time.monotonic() + quiet_s
            while time.monotonic() < quiet_until and count == sum(len(c.messages) for c in collectors):
                self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()


class Collector:
    """Every message of a subscription, with its arrival time: when Fast DDS received it (the
    rmw message info's received_timestamp, system clock, s), not when Python got round to it."""

    def __init__(self, peer: Peer, node, msg_type, topic, qos, **kwargs):
        self.messages = []
        self.arrivals = []
        self.subscription = node.create_subscription(msg_type, topic, self._on_message, qos, **kwargs)

    def _on_message(self, message, info):
        self.messages.append(message)
        self.arrivals.append(info["received_timestamp"] / 1e9)

    def plain(self):
        return [plain(m) for m in self.messages]


# ----------------------------------------------------------------------------------------------
# scenarios


def scenario_graph(peer: Peer, args):
    """What rclpy's graph API shows once every expected node (with its endpoints) is there."""
    node = peer.node("graph_probe")
    expected = {tuple(n) for n in args["nodes"]}
    minimum = {tuple(k): v for k, v in args["minimum_endpoints"]}
    peer.ready()

    def by_node(query, name, namespace):
        try:
            return sorted((topic, sorted(types)) for topic, types in query(name, namespace))
        except Exception:  # the node vanished or is not known yet
            return []

    def snapshot():
        nodes = set(node.get_node_names_and_namespaces())
        per_node = {}
        for name, namespace in sorted(nodes & expected):
            per_node[f"{namespace.rstrip('/')}/{name}"] = {
                "publishers": by_node(node.get_publisher_names_and_types_by_node, name, namespace),
                "subscriptions": by_node(node.get_subscriber_names_and_types_by_node, name, namespace),
                "services": by_node(node.get_service_names_and_types_by_node, name, namespace),
                "clients": by_node(node.get_client_names_and_types_by_node, name, namespace),
            }
        return nodes, per_node

    def complete():
        nodes, per_node = snapshot()
        if not expected <= nodes:
            return False
        for (name, namespace), count in minimum.items():
            entry = per_node[f"{namespace.rstrip('/')}/{name}"]
            if sum(len(entry[k]) for k in ("publishers", "subscriptions", "services")) < count:
                return False
        return True

    peer.spin_until(complete, what=f"nodes {sorted(expected)} and their endpoints")
    # One more graph round so that late endpoints of the same participants show too.
    settle_until = time.monotonic() + float(args.get("settle_s", 1.0))
    peer.spin_until(lambda: time.monotonic() > settle_until, what="the graph to settle")
    nodes, per_node = snapshot()
    topics = sorted((t, sorted(types)) for t, types in node.get_topic_names_and_types())
    endpoints = {}
    for topic, _types in topics:
        infos = [("publisher", i) for i in node.get_publishers_info_by_topic(topic)]
        infos += [("subscription", i) for i in node.get_subscriptions_info_by_topic(topic)]
        endpoints[topic] = [
            {
                "kind": kind,
                "node": info.node_name,
                "namespace": info.node_namespace,
                "type": info.topic_type,
                "type_hash_version": info.topic_type_hash.version,
                "type_hash": bytes(info.topic_type_hash.value).hex(),
                "reliability": info.qos_profile.reliability.name,
                "durability": info.qos_profile.durability.name,
            }
            for kind, info in infos
        ]
    return {
        "nodes": sorted(nodes),
        "per_node": per_node,
        "topics": topics,
        "services": sorted((s, sorted(types)) for s, types in node.get_service_names_and_types()),
        "endpoints": endpoints,
    }


def scenario_lqr_controller(peer: Peer, args):
    """An rclpy controller for a lockstep plant_sim: each new `state` stamp is answered with
    V = -K·x (clipped at the limit if one is set) stamped alike, a re-sent state with the same
    answer. Beside it, a second node with use_sim_time:=true, whose clock and a 0.1 s timer on
    it follow /clock. Runs until the test asks it to stop (the plant has exited)."""
    from balancebot_msgs.msg import AppliedDisturbance, StateEstimate, VoltageCommand
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState

    gain = [float(k) for k in args["gain"]]
    limit = float(args.get("voltage_limit_v", 0.0))
    node = peer.node("rclpy_lqr")
    follower = peer.node("sim_time_follower", parameter_overrides=[Parameter("use_sim_time", value=True)])
    commands = node.create_publisher(VoltageCommand, "voltage_command", reliable(10))
    answered = {}
    states = []
    follower_now_at_state = []

    def on_state(state):
        key = stamp_ns(state.header.stamp)
        if key not in answered:
            x = (state.position, state.velocity, state.tilt, state.tilt_rate)
            voltage = -(gain[0] * x[0] + gain[1] * x[1] + gain[2] * x[2] + gain[3] * x[3])
            saturated = limit > 0.0 and abs(voltage) > limit
            if saturated:
                voltage = math.copysign(limit, voltage)
            command = VoltageCommand()
            command.header.stamp = state.header.stamp
            command.voltage = voltage
            command.saturated = saturated
            answered[key] = command
            states.append(plain(state))
            follower_now_at_state.append([key, follower.get_clock().now().nanoseconds])
        commands.publish(answered[key])

    node.create_subscription(StateEstimate, "state", on_state, reliable(100))
    clock = Collector(peer, node, Clock, "clock", reliable(1000))
    disturbance = Collector(peer, node, AppliedDisturbance, "disturbance", reliable(1000))
    imu = Collector(peer, node, Imu, "imu", best_effort(1000))
    joints = Collector(peer, node, JointState, "joint_states", best_effort(1000))
    timer_ticks = []
    follower.create_timer(0.1, lambda: timer_ticks.append(follower.get_clock().now().nanoseconds))
    peer.ready()
    # the disturbance node publishes each period once (ahead of the clock): hear it before the
    # plant starts the clock
    peer.announce_publishers(node, ["disturbance"])
    peer.spin_until(peer.stop_requested, timeout=float(args.get("timeout_s", 240)), what="the plant to finish")
    # What is still queued (the last clock, IMU and joint samples) is taken before the end.
    peer.drain([clock, disturbance, imu, joints])
    return {
        "states": states,
        "commands": {str(k): plain(c) for k, c in answered.items()},
        "clock": [stamp_ns(c.clock) for c in clock.messages],
        "disturbance": disturbance.plain(),
        "imu": imu.plain(),
        "joint_states": joints.plain(),
        "follower_now_at_state": follower_now_at_state,
        "follower_now_at_end": follower.get_clock().now().nanoseconds,
        "follower_use_sim_time": follower.get_parameter("use_sim_time").value,
        "timer_ticks": timer_ticks,
    }


def scenario_play_states(peer: Peer, args):
    """The plant's part for a lockstep controller: publishes the given states one stamp at a
    time (re-sent every 100 ms until answered) and records each `voltage_command` and
    `controller/status`."""
    from balancebot_msgs.msg import ControllerStatus, StateEstimate, VoltageCommand

    node = peer.node("rclpy_plant")
    states = node.create_publisher(StateEstimate, "state", reliable(10))
    answers = {}

    def on_command(command):
        answers.setdefault(stamp_ns(command.header.stamp), plain(command))

    node.create_subscription(VoltageCommand, "voltage_command", on_command, reliable(100))
    status = Collector(peer, node, ControllerStatus, "controller/status", reliable(1000))
    peer.ready()
    peer.spin_until(lambda: states.get_subscription_count() > 0 and node.count_publishers("voltage_command") > 0,
                    what="the controller's state subscription and command publisher")
    for row in args["rows"]:
        message = StateEstimate()
        key = round(row["t"] * 1e9)
        message.header.stamp = to_stamp(key)
        message.header.frame_id = "base_link"
        message.position, message.velocity, message.tilt, message.tilt_rate = (
            row["x"], row["x_dot"], row["theta"], row["theta_dot"])
        deadline = time.monotonic() + TIMEOUT_S
        while key not in answers:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no voltage_command for the state stamped {row['t']} s")
            states.publish(message)
            resend = time.monotonic() + 0.1
            peer.spin_until(lambda: key in answers or time.monotonic() > resend, what="an answer")
    last = round(args["rows"][-1]["t"] * 1e9)
    peer.spin_until(lambda: any(stamp_ns(s.header.stamp) >= last - 20_000_000 for s in status.messages),
                    what="the status of the last periods")
    return {"commands": {str(k): v for k, v in answers.items()}, "status": status.plain()}


class ControllerFeed:
    """Keeps a lockstep controller stepping: each `feed(n)` sends n new states (the same
    values, stamps 1 ms apart) and waits for each answer."""

    def __init__(self, peer, node, tilt):
        from balancebot_msgs.msg import ControllerStatus, StateEstimate, VoltageCommand

        self.peer = peer
        self.tilt = tilt
        self.k = 0
        self.answers = {}
        self.order = []
        self.states = node.create_publisher(StateEstimate, "state", reliable(10))
        node.create_subscription(VoltageCommand, "voltage_command", self._on_command, reliable(100))
        self.status = Collector(peer, node, ControllerStatus, "controller/status", reliable(1000))
        self.node = node
        self.StateEstimate = StateEstimate

    def _on_command(self, command):
        self.answers.setdefault(stamp_ns(command.header.stamp), command.voltage)

    def connected(self):
        return self.states.get_subscription_count() > 0 and self.node.count_publishers("voltage_command") > 0

    def feed(self, n, label):
        for _ in range(n):
            self.k += 1
            key = self.k * 1_000_000
            message = self.StateEstimate()
            message.header.stamp = to_stamp(key)
            message.header.frame_id = "base_link"
            message.tilt = self.tilt
            deadline = time.monotonic() + TIMEOUT_S
            while key not in self.answers:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no voltage_command for state {self.k}")
                self.states.publish(message)
                resend = time.monotonic() + 0.1
                self.peer.spin_until(lambda: key in self.answers or time.monotonic() > resend, what="an answer")
            self.order.append([label, key, self.answers[key]])

    def settled_status(self, label):
        """After a request that changes the controller: feeds 4 more states and returns the
        first status stamped 2 or more states after the request. A parameter set is applied
        by the loop between two states, so it is in force from the second state on; the status
        comes every second state (run.status_period_s = 2 periods)."""
        first_ns = (self.k + 2) * 1_000_000
        self.feed(4, label)
        after = lambda: [s for s in self.status.messages if stamp_ns(s.header.stamp) >= first_ns]  # noqa: E731
        self.peer.spin_until(lambda: after(), what=f"a status stamped {first_ns / 1e9} s or later ({label})")
        return plain(min(after(), key=lambda s: stamp_ns(s.header.stamp)))


def parameter_value(p):
    """rcl_interfaces/ParameterValue as (type, value)."""
    from rcl_interfaces.msg import ParameterType

    fields = {
        ParameterType.PARAMETER_BOOL: "bool_value", ParameterType.PARAMETER_INTEGER: "integer_value",
        ParameterType.PARAMETER_DOUBLE: "double_value", ParameterType.PARAMETER_STRING: "string_value",
        ParameterType.PARAMETER_BOOL_ARRAY: "bool_array_value",
        ParameterType.PARAMETER_INTEGER_ARRAY: "integer_array_value",
        ParameterType.PARAMETER_DOUBLE_ARRAY: "double_array_value",
        ParameterType.PARAMETER_STRING_ARRAY: "string_array_value",
    }
    field = fields.get(p.type)
    return [p.type, plain(getattr(p, field)) if field else None]


def scenario_parameters(peer: Peer, args):
    """rcl's parameter client (what `ros2 param` uses) against a lockstep controller that this
    peer keeps stepping, with /rosout and /parameter_events recorded."""
    from rcl_interfaces.msg import Log, ParameterEvent
    from rclpy.parameter_client import AsyncParameterClient

    node = peer.node("param_client")
    feed = ControllerFeed(peer, node, tilt=float(args["tilt"]))
    rosout = Collector(peer, node, Log, "/rosout", reliable(1000))
    events = Collector(peer, node, ParameterEvent, "/parameter_events", reliable(1000))
    client = AsyncParameterClient(node, args["target"])
    peer.ready()
    peer.spin_until(feed.connected, what="the controller's state and command endpoints")
    if not client.wait_for_services(timeout_sec=TIMEOUT_S):
        raise TimeoutError(f"parameter services of {args['target']} not found")
    out = {}
    names = args["names"]
    out["list"] = sorted(peer.result_of(client.list_parameters(), "list_parameters").result.names)
    out["get"] = [parameter_value(v) for v in peer.result_of(client.get_parameters(names), "get_parameters").values]
    out["describe"] = [plain(d) for d in peer.result_of(client.describe_parameters(names), "describe").descriptors]
    out["types"] = list(peer.result_of(client.get_parameter_types(names), "get_parameter_types").types)

    def set_(label, params, atomically=False):
        if atomically:
            response = peer.result_of(client.set_parameters_atomically(params), label)
            results = [plain(response.result)]
        else:
            response = peer.result_of(client.set_parameters(params), label)
            results = [plain(r) for r in response.results]
        status = feed.settled_status(label)
        get = peer.result_of(client.get_parameters(["strategy", "voltage_limit_v"]), "get after " + label)
        out.setdefault("sets", []).append({
            "label": label, "results": results, "after": [parameter_value(v) for v in get.values],
            "status": status,
        })

    feed.feed(int(args["steps_before"]), "lqr")
    set_("strategy smc", [Parameter("strategy", value="smc")])
    feed.feed(int(args["steps_after"]), "smc")
    set_("strategy integer", [Parameter("strategy", value=3)])
    set_("strategy unknown", [Parameter("strategy", value="warp-drive")])
    set_("undeclared", [Parameter("no_such_parameter", value=1.0)])
    set_("control period", [Parameter("control_period_s", value=0.002)])  # fixed at start-up
    # out of range at run time: refused with the reason, the node keeps running (issue 15)
    set_("voltage negative", [Parameter("voltage_limit_v", value=-1.0)])
    set_("voltage nan", [Parameter("voltage_limit_v", value=float("nan"))])
    set_("atomically good", [Parameter("strategy", value="pd"), Parameter("voltage_limit_v", value=11.0)],
         atomically=True)
    set_("atomically bad", [Parameter("strategy", value="lqr"), Parameter("voltage_limit_v", value="high")],
         atomically=True)
    peer.spin_until(lambda: any("warp-drive" in m.msg for m in rosout.messages if m.name == "controller"),
                    what="the controller's /rosout line about the refused strategy")
    out["commands"] = feed.order
    out["status"] = feed.status.plain()
    out["rosout"] = [m for m in rosout.plain() if m["name"] != "param_client"]
    out["parameter_events"] = events.plain()
    return out


def scenario_services(peer: Peer, args):
    """controller/set_strategy (the generated srv) and disturbance/trigger (std_srvs/Trigger)."""
    from balancebot_msgs.msg import AppliedDisturbance
    from balancebot_msgs.srv import SetStrategy
    from std_srvs.srv import Trigger

    node = peer.node("service_client")
    feed = ControllerFeed(peer, node, tilt=0.02)
    set_strategy = node.create_client(SetStrategy, "controller/set_strategy")
    trigger = node.create_client(Trigger, "disturbance/trigger")
    disturbance = Collector(peer, node, AppliedDisturbance, "disturbance", reliable(1000))
    peer.ready()
    peer.spin_until(feed.connected, what="the controller's state and command endpoints")
    for client, name in ((set_strategy, "controller/set_strategy"), (trigger, "disturbance/trigger")):
        peer.spin_until(client.service_is_ready, what=f"service {name}")
    out = {"set_strategy": []}
    feed.feed(5, "before")
    for strategy in args["strategies"]:
        response = peer.result_of(set_strategy.call_async(SetStrategy.Request(strategy=strategy)),
                                  f"SetStrategy {strategy}")
        status = feed.settled_status(strategy)
        out["set_strategy"].append({"request": strategy, "response": plain(response), "status": status})

    # The disturbance node (realtime) publishes every few ms; once its start-up pulse is over,
    # a trigger plays the profile again from the moment of the call.
    quiet_after = float(args["pulse_end_s"])
    peer.spin_until(lambda: len(disturbance.messages) > 0, what="the first /disturbance")
    first_ns = stamp_ns(disturbance.messages[0].header.stamp)
    peer.spin_until(lambda: stamp_ns(disturbance.messages[-1].header.stamp) > first_ns + quiet_after * 1e9,
                    what="the start-up pulse to pass")
    before = len(disturbance.messages)
    called_ns = time.time_ns()
    response = peer.result_of(trigger.call_async(Trigger.Request()), "disturbance/trigger")
    answered_ns = time.time_ns()
    peer.spin_until(lambda: stamp_ns(disturbance.messages[-1].header.stamp) > answered_ns + quiet_after * 1e9,
                    what="the triggered pulse to pass")
    out["trigger"] = {
        "response": plain(response), "called_ns": called_ns, "answered_ns": answered_ns,
        "before": disturbance.plain()[:before], "after": disturbance.plain()[before:],
    }
    return out


def scenario_hw_bridge(peer: Peer, args):
    """hw_bridge/arm and hw_bridge/disarm (std_srvs/Trigger) with hw_bridge/status recorded."""
    from balancebot_msgs.msg import BridgeStatus, StateEstimate, VoltageCommand
    from std_srvs.srv import Trigger

    node = peer.node("bridge_client")
    status = Collector(peer, node, BridgeStatus, "hw_bridge/status", reliable(1000))
    state = Collector(peer, node, StateEstimate, "state", reliable(1000))
    commands = node.create_publisher(VoltageCommand, "voltage_command", reliable(10))
    arm = node.create_client(Trigger, "hw_bridge/arm")
    disarm = node.create_client(Trigger, "hw_bridge/disarm")
    peer.ready()
    for client, name in ((arm, "hw_bridge/arm"), (disarm, "hw_bridge/disarm")):
        peer.spin_until(client.service_is_ready, what=f"service {name}")
    peer.spin_until(lambda: any(s.link == "up" and s.estimator != "calibrating" for s in status.messages),
                    what="hw_bridge/status with the link up and calibration done")
    out = {}

    def zero_command():
        command = VoltageCommand()
        command.header.stamp = node.get_clock().now().to_msg()
        commands.publish(command)

    def call(client, label):
        n = len(status.messages)
        response = peer.result_of(client.call_async(Trigger.Request()), label)
        return response, n

    timer = node.create_timer(0.01, zero_command)  # keeps the command watchdog fed while armed
    # Armed shows in the next status; a loaded machine can trip the link watchdog first (that
    # disarms, and the next arm is a new request), so an arm whose status never came is repeated.
    out["arm_attempts"] = 0
    deadline = time.monotonic() + TIMEOUT_S
    while True:
        response, n = call(arm, "hw_bridge/arm")
        out["arm_attempts"] += 1
        out["arm"] = plain(response)
        settle = time.monotonic() + 5.0
        peer.spin_until(lambda: any(s.armed for s in status.messages[n:]) or time.monotonic() > settle,
                        what="hw_bridge/status after arm")
        if any(s.armed for s in status.messages[n:]):
            break
        if time.monotonic() > deadline:
            raise TimeoutError(f"hw_bridge/status never showed armed after {out['arm_attempts']} arms")
    armed_ns = time.time_ns()
    response, n = call(disarm, "hw_bridge/disarm")
    out["disarm"] = plain(response)
    peer.spin_until(lambda: any(not s.armed for s in status.messages[n:]), what="hw_bridge/status disarmed")
    node.destroy_timer(timer)
    out["armed_ns"] = armed_ns
    out["status"] = status.plain()
    out["state"] = state.plain()[-200:]
    return out


def scenario_qos(peer: Peer, args):
    """Subscriptions with the sensor-data and the default (reliable) profiles on the best-effort
    and the reliable topics of a realtime plant_sim; incompatible pairs are reported by rclpy's
    QoS events (our callbacks count them). One reliable /imu subscription is left with rclpy's
    default event handler, which logs a warning: the harness must catch that one."""
    from balancebot_msgs.msg import StateEstimate, VoltageCommand
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    from sensor_msgs.msg import Imu, JointState

    node = peer.node("qos_probe")
    default_profile = QoSProfile(depth=10)  # rclpy's default: reliable, volatile, keep-last 10
    incompatible = {}

    def counting(label):
        def on_event(event):
            incompatible.setdefault(label, []).append(
                {"total_count": event.total_count, "last_policy_kind": event.last_policy_kind.name})
        return on_event

    subs = {}
    for topic, msg_type in (("imu", Imu), ("joint_states", JointState), ("state", StateEstimate)):
        for profile_name, profile in (("sensor_data", qos_profile_sensor_data), ("default", default_profile)):
            label = f"{topic}/{profile_name}"
            subs[label] = Collector(peer, node, msg_type, topic, profile,
                                    event_callbacks=SubscriptionEventCallbacks(incompatible_qos=counting(label)))
    # left with rclpy's own handler: it logs a warning for the incompatible pair
    subs["imu/default-handler"] = Collector(peer, node, Imu, "imu", default_profile)
    # a best-effort writer to the plant's reliable voltage_command reader
    node.create_publisher(VoltageCommand, "voltage_command", best_effort(10),
                          event_callbacks=PublisherEventCallbacks(incompatible_qos=counting("voltage_command/best_effort")))
    peer.ready()
    expected_incompatible = set(args["expected_incompatible"])
    peer.spin_until(lambda: all(len(subs[label].messages) >= 20 for label in args["expected_receiving"])
                    and expected_incompatible <= incompatible.keys(),
                    what=f"samples on {args['expected_receiving']} and incompatible-QoS events on "
                         f"{sorted(expected_incompatible)} (events so far: {sorted(incompatible)})")
    return {
        "received": {label: len(c.messages) for label, c in subs.items()},
        "incompatible": incompatible,
        "imu_sensor_data": subs["imu/sensor_data"].plain()[-5:],
    }


def complete_pass(stamps, first_ns, last_ns, step_ns):
    """The index at which `stamps` holds first_ns, first_ns + step_ns, …, last_ns in a row, or None."""
    want = (last_ns - first_ns) // step_ns + 1
    run_start, run = None, 0
    for i, s in enumerate(stamps):
        if s == first_ns:
            run_start, run = i, 1
        elif run_start is not None and s == first_ns + run * step_ns:
            run += 1
        else:
            run_start, run = None, 0
        if run == want:
            return run_start
    return None


def scenario_receive(peer: Peer, args):
    """Records the given topics (name, type, reliable?) with arrival times until told to stop,
    or, with `complete`, until each topic there has received one whole pass of stamps (a
    looping replay), then takes what is still queued."""
    import importlib

    node = peer.node("replay_listener")
    collectors = {}
    for topic, type_name, is_reliable in args["topics"]:
        package, _, name = type_name.split("/")
        msg_type = getattr(importlib.import_module(f"{package}.msg"), name)
        qos = reliable(10000) if is_reliable else best_effort(10000)
        collectors[topic] = Collector(peer, node, msg_type, topic, qos)
    complete = args.get("complete")

    def done():
        if peer.stop_requested():
            return True
        if not complete:
            return False
        return all(
            complete_pass([stamp_ns(m.header.stamp) for m in collectors[t].messages],
                          complete["first_ns"], complete["last_ns"], complete["step_ns"]) is not None
            for t in complete["topics"])

    peer.ready()
    peer.spin_until(done, timeout=float(args.get("timeout_s", 120)),
                    what="the end of the replay" if not complete else f"a whole pass of {complete['topics']}")
    if not complete:  # a looping replay never goes quiet, and the pass is there
        peer.drain(collectors.values())
    return {topic: {"messages": c.plain(), "arrivals": c.arrivals} for topic, c in collectors.items()}


SCENARIOS = {name[len("scenario_"):]: f for name, f in globals().items() if name.startswith("scenario_")}


def main():
    scenario, args_path, result_path, work_dir = sys.argv[1:5]
    args = json.loads(pathlib.Path(args_path).read_text())
    rclpy.init(args=["--ros-args", *args.get("ros_args", [])])
    peer = Peer(pathlib.Path(work_dir))
    try:
        result = {"ok": True, "result": SCENARIOS[scenario](peer, args)}
    except Exception:
        result = {"ok": False, "error": traceback.format_exc()}
    finally:
        peer.close()
        rclpy.shutdown()
    pathlib.Path(result_path).write_text(json.dumps(result))
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
