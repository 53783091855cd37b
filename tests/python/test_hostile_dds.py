"""The realtime closed loop (plant_sim at 1 kHz + the controller) under hostile DDS input from
a Cyclone DDS peer and an rclpy parameter client, all on loopback, on a ROS_DOMAIN_ID of its own.

Hostile input, all of the right types (issue 15, item 4):
* `state` → controller: NaN / ±inf fields, a stamp of sec = 2³¹−1, stamps going backwards
  (sec = 1), and one sample with a 1 MB `frame_id` (DATA_FRAG on the wire);
* `voltage_command` → plant_sim: NaN, ±inf, ±1e308, stamps going backwards, one 1 MB `frame_id`;
* `disturbance` → both: NaN in body_force / pitch_torque / voltage / value / position_offset,
  one 1 MB `frame_id`;
* `controller/set_strategy` (rmw_cyclonedds framing): 2,000 requests written back to back,
  half for the active strategy, half for unknown ones;
* `voltage_limit_v` parameter sets at ~1 kHz for 3 s (rclpy AsyncParameterClient, a separate
  process on rmw_fastrtps_cpp), alternating valid values and refused ones (NaN, −1); the
  controller checks 200 a second at most and refuses the rest with that reason.

Properties, against a clean baseline run of the same loop (same processes and peers, no
hostile samples):
* each node keeps its loop period: missed deadlines (the `balancebot-timing` line each prints
  when it stops) ≤ baseline + 1 % of its cycles; a spoiled attempt is run again (baseline and
  hostile both, at most 3 attempts, none begun after 55 s), as tests/tests/loop_stalls.rs does;
* the robot stays up: every trajectory row finite, |θ| < 0.25 rad throughout. A fall in a run
  whose plant loop stalled > 50 ms (it then integrates the stalled periods open loop) counts as
  a spoiled attempt, not a failure; any other fall fails at once;
* nothing crashes: both nodes exit 0;
* each node refuses and counts: the controller's `controller/status` diagnostic entries and
  plant_sim's stop summary (`inputs: …`; it has no status topic) count what was sent.

plant_sim runs with `voltage_saturation: true` (a motor driver cannot exceed its supply): with
the paper's ideal motor (the default, `false`) a finite 1e308 V command is integrated as such.
"""
import json
import math
import os
import re
import subprocess
import sys
import textwrap
import time

import pytest

from test_dds_cyclone import RustNode
from test_nodes_cyclone import Bus, cdds, read_csv, stdout_lines, take, wait_for, wait_matched  # noqa: F401

START_TIMEOUT_S = 30.0  # discovery and start-up on a loaded 2-core machine
RUN_S = 7.0  # plant_sim's run.duration_s (from its first command)
HOSTILE_S = 3.0  # how long hostile samples are sent, starting at the plant's first command
PARAM_RATE_HZ = 1000.0
SERVICE_FLOOD = 2000
ONE_MB = 1 << 20
TILT0 = 0.05
MAX_TILT_RAD = 0.25
MISSED_ALLOWANCE = 0.01  # of the cycles, over the baseline's misses
STALL_US = 50_000  # a plant wake-up this late is a stall of the machine (spoils the attempt)
MAX_ATTEMPTS = 3
FIFO_PRIORITY = 50
RETRY_BEFORE_S = 55.0  # no further attempt after this long (the test stays ≲ 90 s)

# The parameter client: its own process and RMW (rclpy's rmw_fastrtps_cpp from the Jazzy
# wheels). Waits for the controller's parameter services, prints one JSON line, then on "go"
# on stdin sets voltage_limit_v every 1/rate s for `seconds`, and prints the tally.
PARAM_PEER = textwrap.dedent(r'''
    import json, math, sys, time
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    target, timeout_s, rate_hz, seconds = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
    rclpy.init()
    node = rclpy.create_node("hostile_param_peer")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    client = AsyncParameterClient(node, target)
    ready = client.wait_for_services(timeout_sec=timeout_s)
    print(json.dumps({"services": ready}), flush=True)
    if not ready:
        sys.exit(3)
    sys.stdin.readline()
    values = [11.5, float("nan"), 12.0, -1.0]  # valid and changed, refused, valid and changed, refused
    futures = []
    period = 1.0 / rate_hz
    start = time.monotonic()
    k = 0
    while time.monotonic() - start < seconds:
        value = values[k % len(values)]
        futures.append((math.isfinite(value) and value > 0, client.set_parameters([Parameter("voltage_limit_v", value=value)])))
        k += 1
        deadline = start + k * period
        while True:  # answers taken while waiting for the next set's time (no busy wait)
            left = deadline - time.monotonic()
            if left <= 0:
                break
            executor.spin_once(timeout_sec=left)
    sent_s = time.monotonic() - start
    drain_until = time.monotonic() + 10.0
    while time.monotonic() < drain_until and not all(f.done() for _, f in futures):
        executor.spin_once(timeout_sec=0.01)
    tally = {"sent": len(futures), "sent_valid": sum(v for v, _ in futures), "seconds": sent_s,
             "answered": 0, "successful": 0, "refused": 0, "throttled": 0, "wrong": 0}
    for valid, future in futures:
        if not future.done() or future.result() is None:
            continue
        tally["answered"] += 1
        results = future.result().results
        ok = all(r.successful for r in results)
        throttled = not ok and all("faster than" in r.reason for r in results)
        tally["successful" if ok else "refused"] += 1
        tally["throttled"] += throttled
        # a valid set may be refused only by the rate limit, an invalid one never accepted
        tally["wrong"] += (ok and not valid) or (not ok and valid and not throttled)
    print(json.dumps(tally), flush=True)
    node.destroy_node()
    rclpy.shutdown()
''')


def fifo_priority() -> int:
    """The SCHED_FIFO priority both nodes run at (`run.realtime_priority`, as a deployment
    would), so that the test's own peers (Python, at normal priority) do not starve them: what
    is measured is how the nodes handle hostile input. 0 (the default scheduler) where the
    machine does not allow SCHED_FIFO."""
    try:
        allowed = subprocess.run(["chrt", "-f", str(FIFO_PRIORITY), "true"], capture_output=True).returncode == 0
    except OSError:
        allowed = False
    return FIFO_PRIORITY if allowed else 0


def jazzy_available() -> bool:
    try:
        import rclpy  # noqa: F401
        import rmw_fastrtps_cpp  # noqa: F401
    except ImportError:
        return False
    return True


class ParamPeer:
    """The rclpy parameter client process (reaped by `stop` on every path)."""

    def __init__(self, domain: int, script_path):
        script_path.write_text(PARAM_PEER)
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   RMW_IMPLEMENTATION="rmw_fastrtps_cpp")
        env.pop("ROS_LOCALHOST_ONLY", None)
        env.pop("ROS_STATIC_PEERS", None)
        self.proc = subprocess.Popen(
            [sys.executable, str(script_path), "controller", str(START_TIMEOUT_S), str(PARAM_RATE_HZ), str(HOSTILE_S)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        )

    def wait_ready(self) -> bool:
        line = self.proc.stdout.readline()
        return bool(line) and json.loads(line).get("services") is True

    def go(self):
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()

    def tally(self, timeout: float) -> dict:
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            raise AssertionError("the rclpy parameter client did not finish")
        assert self.proc.returncode == 0, err
        return json.loads(out.strip().splitlines()[-1])

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate()


def timing_of(lines: list[str], node: str) -> dict:
    reports = [json.loads(l.split(" ", 1)[1]) for l in lines if l.startswith("balancebot-timing ")]
    assert reports, f"{node} printed no balancebot-timing line: {lines[-5:]}"
    return reports[-1]


def plant_inputs(lines: list[str]) -> dict[str, int]:
    summary = next((l for l in lines if l.startswith("plant_sim realtime:")), None)
    assert summary is not None, lines[-5:]
    match = re.search(r"inputs: ((?:\w+=\d+ ?)+)", summary)
    assert match, f"plant_sim's summary counts no inputs: {summary}"
    return {k: int(v) for k, v in (item.split("=") for item in match.group(1).split())}


def diagnostics(status) -> dict[str, float]:
    return dict(zip(status.diagnostic_names, status.diagnostic_values))


def qos_deep(cdds, depth: int):
    Policy = cdds.core.Policy
    return cdds.core.Qos(
        Policy.Reliability.Reliable(cdds.duration(seconds=1)), Policy.History.KeepLast(depth),
        Policy.Durability.Volatile, Policy.DataRepresentation(use_cdrv0_representation=True),
    )


def stamp_now():
    from dds_types import Time

    nanos = time.time_ns()
    return Time(sec=nanos // 1_000_000_000, nanosec=nanos % 1_000_000_000)


class Hostile:
    """The Cyclone side: hostile writers and what was sent through them."""

    def __init__(self, bus: Bus):
        from dds_types import (
            AppliedDisturbance, ControllerStatus, SetStrategyReplyCyclone, SetStrategyRequestCyclone,
            StateEstimate, VoltageCommand,
        )

        self.bus = bus
        cdds = bus.cdds
        p = bus.participant
        self.status = bus.reader("rt/controller/status", ControllerStatus, reliable=True, depth=50)
        self.states = bus.writer("rt/state", StateEstimate, reliable=True, depth=64)
        self.commands = bus.writer("rt/voltage_command", VoltageCommand, reliable=True, depth=64)
        self.disturbances = bus.writer("rt/disturbance", AppliedDisturbance, reliable=True, depth=64)
        request_topic = cdds.topic.Topic(p, "rq/controller/set_strategyRequest", SetStrategyRequestCyclone)
        self.requests = cdds.pub.DataWriter(p, request_topic, qos=qos_deep(cdds, SERVICE_FLOOD))
        reply_topic = cdds.topic.Topic(p, "rr/controller/set_strategyReply", SetStrategyReplyCyclone)
        self.replies = cdds.sub.DataReader(p, reply_topic, qos=qos_deep(cdds, SERVICE_FLOOD))
        self.sent = dict.fromkeys(
            ["nan_states", "future_states", "backwards_states", "nan_commands", "huge_commands",
             "backwards_commands", "nan_disturbances", "nan_offset_disturbances", "requests_known",
             "requests_unknown"], 0)
        self.reply_log = []
        self.newest_status = None

    def matched(self) -> bool:
        return all(wait_matched(w, START_TIMEOUT_S) for w in (self.states, self.commands, self.disturbances,
                                                               self.requests)) and wait_matched(self.replies)

    def poll(self):
        for s in take(self.status, 50):
            self.newest_status = s
        self.reply_log.extend(take(self.replies, 512))

    def one_megabyte_samples(self):
        """One sample of each type with a 1 MB frame_id, each also carrying a NaN (so a node
        that receives it must refuse and count it)."""
        from dds_types import AppliedDisturbance, Header, StateEstimate, VoltageCommand

        big = "x" * ONE_MB
        self.states.write(StateEstimate(header=Header(stamp=stamp_now(), frame_id=big), tilt=math.nan))
        self.commands.write(VoltageCommand(header=Header(stamp=stamp_now(), frame_id=big), voltage=math.nan))
        self.disturbances.write(AppliedDisturbance(header=Header(stamp=stamp_now(), frame_id=big),
                                                   body_force=math.nan, position_offset=math.nan))

    def service_flood(self):
        from dds_types import SetStrategyRequestCyclone

        guid = int.from_bytes(bytes.fromhex(str(self.requests.guid).replace("-", ""))[8:16], "little")
        self.guid = guid
        self.asked = {}
        for seq in range(1, SERVICE_FLOOD + 1):
            known = seq % 2 == 0
            strategy = "lqr" if known else f"warp-drive-{seq}"
            self.asked[seq] = known
            self.sent["requests_known" if known else "requests_unknown"] += 1
            self.requests.write(SetStrategyRequestCyclone(client_guid=guid, sequence_number=seq, strategy=strategy))

    def sample(self, k: int):
        """The k-th hostile sample of the rotation (one topic per call)."""
        from dds_types import AppliedDisturbance, Header, StateEstimate, Time, VoltageCommand

        now = Header(stamp=stamp_now(), frame_id="base_link")
        past = Header(stamp=Time(sec=1, nanosec=0), frame_id="base_link")
        future = Header(stamp=Time(sec=2**31 - 1, nanosec=999_999_999), frame_id="base_link")
        kind = k % 12
        if kind == 0:
            self.states.write(StateEstimate(header=now, tilt=math.nan))
            self.sent["nan_states"] += 1
        elif kind == 1:
            self.states.write(StateEstimate(header=now, velocity=math.inf, position=-math.inf))
            self.sent["nan_states"] += 1
        elif kind == 2:
            self.states.write(StateEstimate(header=future, tilt=0.0))
            self.sent["future_states"] += 1
        elif kind == 3:
            self.states.write(StateEstimate(header=past, tilt=0.3))
            self.sent["backwards_states"] += 1
        elif kind in (4, 5, 6):
            voltage = (math.nan, math.inf, -math.inf)[kind - 4]
            self.commands.write(VoltageCommand(header=now, voltage=voltage))
            self.sent["nan_commands"] += 1
        elif kind == 7:
            self.commands.write(VoltageCommand(header=now, voltage=1e308 if k % 24 < 12 else -1e308))
            self.sent["huge_commands"] += 1
        elif kind == 8:
            self.commands.write(VoltageCommand(header=past, voltage=0.0))
            self.sent["backwards_commands"] += 1
        elif kind == 9:
            self.disturbances.write(AppliedDisturbance(header=now, body_force=math.nan, pitch_torque=math.inf))
            self.sent["nan_disturbances"] += 1
        elif kind == 10:
            self.disturbances.write(AppliedDisturbance(header=now, value=math.nan, voltage=-math.inf))
            self.sent["nan_disturbances"] += 1
        else:
            self.disturbances.write(AppliedDisturbance(header=now, position_offset=math.nan))
            self.sent["nan_disturbances"] += 1
            self.sent["nan_offset_disturbances"] += 1


def closed_loop(cdds, tmp_path, label: str, hostile: bool) -> dict:
    """One realtime run of plant_sim + controller; with `hostile`, the hostile input above
    while it runs. Every process is stopped and reaped before this returns or raises."""
    folder = tmp_path / label
    folder.mkdir()
    bus = Bus(cdds, folder)
    peer = None
    try:
        cyclone = Hostile(bus)
        if hostile:
            peer = ParamPeer(bus.domain, folder / "param_peer.py")
        csv_path = folder / "trajectory.csv"
        priority = f"run.realtime_priority:={fifo_priority()}"
        controller = bus.start("controller", {"controller": {}}, "run.time_mode:=realtime", priority,
                               "run.service_framing:=cyclone", "run.status_period_s:=0.05", "voltage_limit_v:=12.0")
        plant = bus.start(
            "plant_sim", {"plant_sim": {"voltage_saturation": True, "initial_state": {"tilt_rad": TILT0}}},
            "run.time_mode:=realtime", priority, "run.control_period_s:=0.001", f"run.duration_s:={RUN_S}",
            f"run.trajectory_csv:={csv_path}",
        )
        assert cyclone.matched(), f"Cyclone endpoints did not match; controller: {controller.stderr[-5:]}"
        if peer is not None:
            assert peer.wait_ready(), "the rclpy parameter client found no parameter services"
        plant_lines = []

        def plant_ready():
            plant_lines.extend(stdout_lines(plant))
            return any(l.startswith("balancebot-ready") for l in plant_lines)

        assert wait_for(plant_ready, START_TIMEOUT_S), f"plant_sim never connected: {plant.stderr[-5:]}"
        started = time.monotonic()
        if hostile:
            peer.go()
            cyclone.one_megabyte_samples()
            cyclone.service_flood()
            k = 0
            while time.monotonic() - started < HOSTILE_S:
                cyclone.sample(k)
                k += 1
                cyclone.poll()
                time.sleep(0.002)
        # the plant stops on its own after RUN_S; the controller then gets SIGTERM
        while plant.proc.poll() is None and time.monotonic() - started < RUN_S + 15:
            cyclone.poll()
            time.sleep(0.05)
        cyclone.poll()
        time.sleep(0.2)
        cyclone.poll()
        last_status = cyclone.newest_status
        tally = peer.tally(20) if peer is not None else None
        plant.stop()
        controller.stop()
        plant_lines.extend(stdout_lines(plant, 1.0))
        controller_lines = stdout_lines(controller, 1.0)
        time.sleep(0.1)
        plant_lines.extend(stdout_lines(plant))
        controller_lines.extend(stdout_lines(controller))
        assert plant.proc.returncode == 0, f"plant_sim exited {plant.proc.returncode}: {plant.stderr[-10:]}"
        assert controller.proc.returncode == 0, f"controller exited {controller.proc.returncode}: {controller.stderr[-10:]}"
        return {
            "label": label,
            "plant_timing": timing_of(plant_lines, "plant_sim"),
            "controller_timing": timing_of(controller_lines, "controller"),
            "plant_inputs": plant_inputs(plant_lines),
            "controller_summary": next((l for l in controller_lines if l.startswith("controller realtime:")), ""),
            "status": last_status,
            "rows": read_csv(csv_path),
            "sent": dict(cyclone.sent),
            "replies": list(cyclone.reply_log),
            "asked": getattr(cyclone, "asked", {}),
            "guid": getattr(cyclone, "guid", None),
            "params": tally,
            "controller_stderr": list(controller.stderr),
            "plant_stderr": list(plant.stderr),
        }
    finally:
        if peer is not None:
            peer.stop()
        bus.close()


class RobotFell(AssertionError):
    def __init__(self, after_stall: bool, message: str):
        super().__init__(message + (" (after a plant stall)" if after_stall else ""))
        self.after_stall = after_stall


def check_up(run: dict):
    rows = run["rows"]
    # one row per cycle; a missed deadline integrates its periods in the next row
    assert rows and rows[-1]["t"] >= RUN_S - 0.01, f"{run['label']}: the trajectory stops at {rows[-1:]}"
    for row in rows:
        assert all(math.isfinite(v) for v in row.values()), (run["label"], row)
    worst = max(abs(r["theta"]) for r in rows)
    if worst >= MAX_TILT_RAD:
        first = next(r for r in rows if abs(r["theta"]) >= MAX_TILT_RAD)
        raise RobotFell(run["plant_timing"]["wake_latency"]["max_us"] > STALL_US, f"{run['label']}: the robot fell (|θ| reached {worst:.3f} rad, first beyond "
                             f"{MAX_TILT_RAD} at t = {first['t']:.3f} s); controller: {run['controller_summary']}; "
                             f"stderr: {run['controller_stderr'][-8:]}")
    return worst


def timing_spoiled(baseline: dict, hostile: dict) -> list[str]:
    """The nodes whose misses under hostile input exceed the baseline's + 1 % of cycles."""
    bad = []
    for node in ("plant_timing", "controller_timing"):
        b, h = baseline[node], hostile[node]
        if h["missed"] > b["missed"] + MISSED_ALLOWANCE * h["cycles"]:
            bad.append(f"{node}: {h['missed']} of {h['cycles']} missed (baseline {b['missed']} of {b['cycles']})")
    return bad


def figures(run: dict) -> str:
    p, c = run["plant_timing"], run["controller_timing"]
    return (f"{run['label']} [{p['options']}]: plant {p['cycles']} cycles, {p['missed']} missed, wake p99 {p['wake_latency']['p99_us']:.0f} µs "
            f"max {p['wake_latency']['max_us']:.0f} µs; controller {c['cycles']} answers, {c['missed']} missed, "
            f"wake p99 {c['wake_latency']['p99_us']:.0f} µs max {c['wake_latency']['max_us']:.0f} µs")


def test_closed_loop_keeps_its_period_and_refuses_hostile_input(cdds, tmp_path):
    if not jazzy_available():
        pytest.fail("rclpy / rmw_fastrtps_cpp (the Jazzy wheels) are not installed in this Python: "
                    "pip install -r tests/python/requirements-jazzy.txt -c tests/python/constraints-jazzy.txt")
    attempts = []
    started = time.monotonic()
    while True:
        n = len(attempts)
        baseline = closed_loop(cdds, tmp_path, f"baseline-{n}", hostile=False)
        hostile = closed_loop(cdds, tmp_path, f"hostile-{n}", hostile=True)
        attempts.append((baseline, hostile))
        print(figures(baseline))
        print(figures(hostile))
        problems = timing_spoiled(baseline, hostile)
        try:
            # the refusals and the robot, on every attempt
            check_refusals(baseline, hostile)
        except RobotFell as fell:
            # The plant integrates a stalled loop's periods at once, open loop: a fall after a
            # stall of the whole machine is noise; any other fall fails the test.
            if not fell.after_stall:
                raise
            problems.append(str(fell))
        if not problems or len(attempts) == MAX_ATTEMPTS or time.monotonic() - started > RETRY_BEFORE_S:
            break
        print(f"attempt {n} spoiled, once more: {problems}")
    assert not problems, f"the loop period was not kept under hostile input ({len(attempts)} attempts): {problems}"


def check_refusals(baseline: dict, hostile: dict):
    base_tilt = check_up(baseline)
    tilt = check_up(hostile)
    print(f"max |θ|: baseline {base_tilt:.4f} rad, hostile {tilt:.4f} rad")
    sent = hostile["sent"]
    print(f"sent: {sent}")
    print(f"plant_sim inputs: baseline {baseline['plant_inputs']}, hostile {hostile['plant_inputs']}")
    print(f"controller: {hostile['controller_summary']}")
    print(f"parameter client: {hostile['params']}")
    # The 1 MB sample of each type carries a NaN: a count one above the small samples sent
    # says it arrived (and was refused), the bare count says it never reached the node.
    arrived = {
        "state": diagnostics(hostile["status"])["rejected_states"] - sent["nan_states"] if hostile["status"] else None,
        "voltage_command": hostile["plant_inputs"]["non_finite_commands"] - sent["nan_commands"],
        "disturbance (plant_sim)": hostile["plant_inputs"]["non_finite_disturbances"] - sent["nan_disturbances"],
        "disturbance (controller)": diagnostics(hostile["status"])["rejected_disturbances"]
        - sent["nan_offset_disturbances"] if hostile["status"] else None,
    }
    print(f"1 MB frame_id samples received and refused (1) or never received (0): {arrived}")
    print(f"controller/status diagnostics: {diagnostics(hostile['status']) if hostile['status'] else None}")

    # The clean run refuses nothing.
    assert baseline["plant_inputs"] == dict.fromkeys(baseline["plant_inputs"], 0), baseline["plant_inputs"]
    base_status = baseline["status"]
    assert base_status is not None, "baseline: no controller/status"
    base_diag = diagnostics(base_status)
    for name in ("rejected_states", "future_states", "out_of_order_states", "rejected_disturbances",
                 "rejected_parameter_sets", "set_strategy_requests"):
        assert base_diag.get(name) == 0.0, (name, base_diag)

    # plant_sim: every non-finite command and disturbance counted (the 1 MB one of each
    # too, if it arrived: the count tells), none applied (rows finite, checked above).
    plant = hostile["plant_inputs"]
    for counted, sent_name in (("non_finite_commands", "nan_commands"), ("non_finite_disturbances", "nan_disturbances")):
        assert sent[sent_name] <= plant[counted] <= sent[sent_name] + 1, (counted, plant, sent)
    assert plant["commands_stamped_backwards"] >= sent["backwards_commands"], (plant, sent)
    voltages = [r["voltage"] for r in hostile["rows"]]
    assert max(abs(v) for v in voltages) <= 12.0, "a command beyond the supply reached the plant"

    # The controller: its status says what it refused.
    status = hostile["status"]
    assert status is not None, "hostile: no controller/status"
    diag = diagnostics(status)
    assert sent["nan_states"] <= diag["rejected_states"] <= sent["nan_states"] + 1, (diag, sent)
    assert diag["future_states"] == sent["future_states"], (diag, sent)
    assert diag["out_of_order_states"] >= sent["backwards_states"], (diag, sent)
    assert sent["nan_offset_disturbances"] <= diag["rejected_disturbances"] <= sent["nan_offset_disturbances"] + 1
    assert math.isfinite(status.voltage) and abs(status.voltage) <= 12.0, status
    assert status.strategy == "lqr", status.strategy
    # SetStrategy: each reply right; the node counted at least every request it answered.
    mine = [r for r in hostile["replies"] if r.client_guid == hostile["guid"]]
    assert mine, "no SetStrategy reply at all under the flood"
    for reply in mine:
        assert reply.success == hostile["asked"][reply.sequence_number], reply
    refused_replies = sum(not r.success for r in mine)
    assert diag["set_strategy_requests"] >= len(mine), (diag, len(mine))
    assert diag["rejected_set_strategy_requests"] >= refused_replies, (diag, refused_replies)
    assert diag["set_strategy_requests"] <= SERVICE_FLOOD
    print(f"SetStrategy: {SERVICE_FLOOD} sent, {len(mine)} replies ({refused_replies} refusals); "
          f"node counted {diag['set_strategy_requests']:.0f} requests, {diag['rejected_set_strategy_requests']:.0f} refused")
    # Parameter sets: every answer right, the counts match the answers; beyond its rate the
    # controller refuses sets unchecked (the reason says so).
    params = hostile["params"]
    assert params["answered"] > 0 and params["wrong"] == 0, params
    assert params["successful"] > 0 and params["throttled"] > 0, params
    # A set whose answer was lost may still have been made or refused, and an applied set
    # counts only if it changed the value (the same valid value twice in a row does not).
    unanswered = params["sent"] - params["answered"]
    assert params["refused"] <= diag["rejected_parameter_sets"] <= params["refused"] + unanswered, (diag, params)
    assert 0 < diag["applied_parameter_sets"] <= params["successful"] + unanswered, (diag, params)
    # Logs stay throttled: far fewer lines than refusals.
    refusals = sum(sent.values())
    for node in ("controller_stderr", "plant_stderr"):
        assert len(hostile[node]) < 200, f"{node}: {len(hostile[node])} lines for {refusals} hostile inputs"
