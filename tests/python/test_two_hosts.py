"""Two hosts over a real link, and its faults (issue 14, part 3; docs/deployment.md).

Two network namespaces joined by a veth pair stand in for the robot (192.0.2.1: plant_sim and
the controller, realtime at 1 kHz) and the workstation (192.0.2.2: disturbance, recorder and a
Cyclone DDS viewer). Every command comes from docs/deployment.md: the fenced blocks marked
`<!-- two-hosts: NAME -->` are read from the doc and run as written (the `sh` blocks by bash
with $ROBOT, $WS, $VR, $VW, $LOSS, $RATE set; the node lines of `robot` and `workstation` inside
`ip netns exec`, with the `export`s of the discovery blocks as their environment), so the doc
cannot drift from what is tested.

- SUBNET (multicast): the run balances, the workstation's bag holds every state the plant
  integrated (each trajectory row's state is in the bag), the bag reads back whole (MCAP CRCs,
  `balancebot bag info` counts = the messages read), `balancebot analyze` works on it, the
  viewer saw /state.
- Static peers (ROS_STATIC_PEERS on both hosts, multicast from the other host dropped by
  nftables, no viewer): the nodes discover each other over unicast (each relays its own
  multicast to the peer, nodes/rosnode/src/static_peers.rs), the workstation's bag holds every
  state, and the nft counters show multicast was there and dropped (the robot's nodes at the
  normal priority here: see run_two_hosts). A static peer that is down
  or unreachable costs the robot nothing (it balances, stops cleanly, logs a line or two).
  BALANCEBOT_STATIC_PEERS_RELAY=off in the environment turns the relay off: the test then fails.
- Faults: 1 % and 10 % loss, a bandwidth cap below the telemetry rate, a 2 s and a 30 s
  partition (nftables drop-all), 2 s of link down on the robot's side; with the controller on
  the robot all in one run after 5 s clean, with the controller on the workstation one run per
  fault. Robot-side controller: the robot stays up, no `state` or `voltage_command` is dropped,
  the 30 s partition makes the loop's writers replace themselves (the doc's `env-loop` window:
  the partitioned recorder falls a window behind), no publish on the robot waits inside DDS
  for 50 ms or more (a full window's wait is 100 ms a call), the bag stays valid and what it lost per fault is counted. Workstation-side
  controller: the plant's watchdog zeroes the motors within run.command_timeout_s of the last
  command it got, and whether the robot is caught again or falls is reported; the time until
  /state reaches the workstation again after the partition is measured.
  BALANCEBOT_RELIABLE_PUBLISH=drop in the environment (full windows drop, writers are not
  replaced) makes the robot-side run fail: the robot falls once a window is full (measured:
  58,655 states dropped).

Every process is stopped with SIGTERM, then SIGKILL after 10 s (a failure); afterwards both
namespaces must be empty of processes, and they are deleted on every path (a fixture
finalizer), with the nftables tables inside them. Needs root and `ip`, `nft`, `tc`: skipped with
the reason otherwise. Figures of each run go to stdout (`pytest -s`) and to
`$BALANCEBOT_TWO_HOSTS_OUT/<test>.json` when that is set.
"""
from collections import Counter
import itertools
import json
import os
import pathlib
import re
import shlex
import shutil
import signal
import string
import subprocess
import time

import pytest

from conftest import REPO, balancebot_path

mcap_reader = pytest.importorskip("mcap.reader")
mcap_ros2_decoder = pytest.importorskip("mcap_ros2.decoder")

DOC = REPO / "docs" / "deployment.md"
BIN_DIR = pathlib.Path(os.environ.get("ROSNODE_BIN_DIR") or balancebot_path().parent)
VENV_BIN = REPO / ".venv" / "bin"
DISCOVERY_TIMEOUT_S = 30.0
STOP_GRACE_S = 10.0
CLEAN_S = 5.0
COMMAND_TIMEOUT_S = 0.05  # run.command_timeout_s in the doc's plant line
FALL_RAD = 0.8  # the controller's safety.fall_tilt_limit_rad
UPRIGHT_RAD = 0.2  # "balances": |tilt| stays below this
# Longest publish on the robot that waited inside DDS, across the faults. What a reader causes
# is the reliable writer's wait for room, 100 ms a call (ros2-client's default when full); a
# replaced writer's first publishes and locks RustDDS's own thread holds stay far below it
# (longest publish in all measured 0.7–2.6 ms at load 4–9, but this VM stops whole processes
# for tens of ms, so wall-clock bounds on calls that did not wait belong to a benchmark:
# BENCHMARKS.md "Readers that stop acknowledging").
READER_WAIT_MS = 50.0
CAP_RATE = "1mbit"  # below the measured telemetry rate (asserted)

_tags = itertools.count()


# --------------------------------------------------------------------------------------------
# the doc's blocks


def doc_blocks() -> dict[str, str]:
    text = DOC.read_text()
    blocks = dict(re.findall(r"<!-- two-hosts: ([\w-]+) -->\n[ \t]*```sh\n(.*?)\n[ \t]*```", text, re.S))
    assert blocks, f"{DOC}: no `<!-- two-hosts: NAME -->` blocks"
    return blocks


def block_lines(block: str) -> list[str]:
    return [line.strip() for line in block.splitlines() if line.strip() and not line.strip().startswith("#")]


def exports(block: str) -> dict[str, str]:
    env = {}
    for line in block_lines(block):
        words = shlex.split(line)
        assert words[0] == "export", f"not an export: {line}"
        for word in words[1:]:
            name, _, value = word.partition("=")
            env[name] = value
    return env


# --------------------------------------------------------------------------------------------
# the two hosts


def tool_missing() -> str | None:
    if os.geteuid() != 0:
        return "network namespaces need root"
    for tool in ("ip", "nft", "tc"):
        if shutil.which(tool) is None:
            return f"no `{tool}` on PATH"
    probe = f"bbprobe{os.getpid() % 100000}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"cannot create a network namespace: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], check=True)
    return None


@pytest.fixture(scope="module")
def can_netns():
    why = tool_missing()
    if why:
        pytest.skip(f"two-host test skipped: {why}")
    for name in ("plant_sim", "controller", "disturbance", "recorder", "balancebot"):
        if not (BIN_DIR / name).exists():
            pytest.fail(f"{BIN_DIR / name} not built: run `cargo build --release --workspace --bins`")


class Proc:
    def __init__(self, host: str, name: str, popen: subprocess.Popen, out: pathlib.Path, err: pathlib.Path):
        self.host, self.name, self.popen, self.out, self.err = host, name, popen, out, err

    def stdout(self) -> str:
        return self.out.read_text(errors="replace") if self.out.exists() else ""

    def stderr(self) -> str:
        return self.err.read_text(errors="replace") if self.err.exists() else ""

    def wait_line(self, prefix: str, timeout: float) -> float | None:
        """Wall time when stdout first had a line starting with `prefix` (None: timeout)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(line.startswith(prefix) for line in self.stdout().splitlines()):
                return time.time()
            if self.popen.poll() is not None:
                raise AssertionError(f"{self.name} ({self.host}) exited {self.popen.returncode} "
                                     f"before '{prefix}':\n{self.stderr()}")
            time.sleep(0.005)
        return None

    def stop(self) -> tuple[int, bool]:
        """SIGTERM, then SIGKILL after STOP_GRACE_S: (exit code, whether it needed the kill)."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)
            try:
                self.popen.wait(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
                return self.popen.returncode, True
        return self.popen.returncode, False


class TwoHosts:
    """The namespaces, the processes started in them and the doc's commands."""

    def __init__(self, tmp_path: pathlib.Path):
        tag = f"{os.getpid() % 10000}x{next(_tags)}"
        self.vars = {"ROBOT": f"bbrobot-{tag}", "WS": f"bbws-{tag}", "VR": f"bbr{tag}", "VW": f"bbw{tag}"}
        self.dir = tmp_path
        self.blocks = doc_blocks()
        self.procs: list[Proc] = []
        self.up = False

    def sh(self, name: str, **extra: str) -> tuple[float, float]:
        """Runs doc block `name` with bash; returns the wall time before and after it."""
        env = dict(os.environ, **self.vars, **extra)
        before = time.time()
        done = subprocess.run(["bash", "-euo", "pipefail", "-c", self.blocks[name]], env=env,
                              capture_output=True, text=True, timeout=30)
        after = time.time()
        assert done.returncode == 0, f"block {name} failed ({done.returncode}):\n{done.stderr}"
        return before, after

    def bring_up(self):
        self.up = True  # a half-made pair is taken down too
        self.sh("link-up")

    def namespace_pids(self) -> list[int]:
        pids = []
        for ns in (self.vars["ROBOT"], self.vars["WS"]):
            out = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True).stdout
            pids += [int(p) for p in out.split()]
        return pids

    def start(self, host: str, line: str, env: dict[str, str]) -> Proc:
        """A node line of the doc inside host's namespace ($VW etc. substituted), in self.dir."""
        words = shlex.split(string.Template(line).substitute(self.vars))
        name = pathlib.Path(words[0]).stem
        ns = self.vars["ROBOT" if host == "robot" else "WS"]
        path = os.pathsep.join([str(BIN_DIR), str(REPO / "tests" / "python"), str(VENV_BIN), os.environ["PATH"]])
        full_env = {k: v for k, v in os.environ.items() if not k.startswith(("ROS_", "RMW_", "CYCLONEDDS"))}
        full_env.update(env, PATH=path)
        out, err = self.dir / f"{host}-{name}.out", self.dir / f"{host}-{name}.err"
        popen = subprocess.Popen(["ip", "netns", "exec", ns, *words], cwd=self.dir, env=full_env,
                                 stdin=subprocess.DEVNULL, stdout=out.open("w"), stderr=err.open("w"))
        proc = Proc(host, name, popen, out, err)
        self.procs.append(proc)
        return proc

    def teardown(self) -> list[str]:
        problems = []
        for proc in self.procs:
            code, killed = proc.stop()
            if killed:
                problems.append(f"{proc.name} ({proc.host}) needed SIGKILL")
        if self.up:
            left = self.namespace_pids()
            if left:
                problems.append(f"processes left in the namespaces: {left}")
                for pid in left:  # started by this test (they are in its namespaces)
                    try:
                        os.kill(pid, signal.SIGTERM)
                    except ProcessLookupError:
                        pass
                time.sleep(2)
                for pid in self.namespace_pids():
                    os.kill(pid, signal.SIGKILL)
            env = dict(os.environ, **self.vars)
            # the doc's block; a half-made pair (bring_up failed midway) makes it stop early
            for line in block_lines(self.blocks["link-down"]):
                subprocess.run(["bash", "-c", line], env=env, capture_output=True)
            listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
            for ns in (self.vars["ROBOT"], self.vars["WS"]):
                if re.search(rf"^{re.escape(ns)}\b", listed, re.M):
                    problems.append(f"namespace {ns} still there")
        return problems


@pytest.fixture
def hosts(can_netns, tmp_path):
    h = TwoHosts(tmp_path)
    failed = []
    try:
        h.bring_up()
        yield h
    finally:
        failed = h.teardown()
    assert not failed, "; ".join(failed)


# --------------------------------------------------------------------------------------------
# one run


def read_rows(path: pathlib.Path) -> list[tuple[float, ...]]:
    lines = path.read_text().splitlines()
    assert lines[0] == "t,x,x_dot,theta,theta_dot,voltage", lines[0]
    return [tuple(float(v) for v in line.split(",")) for line in lines[1:]]


def read_bag(bag: pathlib.Path):
    """(/state [(stamp_s, log_s, x, theta)], /voltage_command [(stamp_s, log_s, voltage)], /imu
    [stamp_s], counts per topic of every message read, with CRCs checked)."""
    files = sorted(bag.glob("*.mcap"))
    assert files, f"no .mcap in {bag}"
    states, commands, imus, counts = [], [], [], {}
    for file in files:
        with open(file, "rb") as f:
            reader = mcap_reader.make_reader(f, validate_crcs=True,
                                             decoder_factories=[mcap_ros2_decoder.DecoderFactory()])
            for _schema, channel, message, decoded in reader.iter_decoded_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                stamp = decoded.header.stamp.sec + decoded.header.stamp.nanosec * 1e-9 \
                    if hasattr(decoded, "header") else None
                if channel.topic == "/state":
                    states.append((stamp, message.log_time * 1e-9, decoded.position, decoded.tilt))
                elif channel.topic == "/voltage_command":
                    commands.append((stamp, message.log_time * 1e-9, decoded.voltage))
                elif channel.topic == "/imu":
                    imus.append(stamp)
    return states, commands, imus, counts


def bag_info_counts(text: str) -> dict[str, int]:
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"^\| (/\S+) \| \S+ \| (\d+) \|$", text, re.M)}


def timing_line(proc: Proc) -> dict:
    for line in proc.stdout().splitlines():
        if line.startswith("balancebot-timing "):
            return json.loads(line.split(" ", 1)[1])
    raise AssertionError(f"{proc.name}: no balancebot-timing line:\n{proc.stdout()[-2000:]}\n{proc.stderr()[-2000:]}")


def tx_bytes(hosts: TwoHosts) -> int:
    out = subprocess.run(["ip", "-n", hosts.vars["ROBOT"], "-j", "-s", "link", "show", hosts.vars["VR"]],
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out)[0]["stats64"]["tx"]["bytes"]


class Run:
    """What one run left: the plant's rows, the bag, the viewer's record, the fault windows."""


def run_two_hosts(hosts: TwoHosts, controller_on: str = "robot", static_peers: bool = False,
                  faults: tuple = (), clean_s: float = CLEAN_S) -> Run:
    """Starts the doc's nodes (the workstation's first), runs `clean_s` from the loop's first
    command, then each fault `(name, on_block, off_block, seconds, settle_s, vars)`, stops
    everything (the robot's nodes first, the recorder last) and reads what they left."""
    b = hosts.blocks
    env = exports(b["env-subnet"])
    robot_env, ws_env = dict(env), dict(env)
    loop_env = exports(b["env-loop"])  # the loop's nodes, wherever they run
    ws_lines = block_lines(b["workstation"])
    robot_lines = block_lines(b["robot"])
    if static_peers:
        # The robot's nodes at the normal priority here: the relay sends the workstation 2.6
        # times SUBNET's traffic, and with the robot's loops at SCHED_FIFO on the same two
        # cores the workstation's recorder overflowed its socket buffer and the bag lacked
        # 1,100-4,800 of ~4,000 states (docs/deployment.md, *Static peers*)
        robot_lines = [re.sub(r" -p run\.realtime_priority:=\d+", "", line) for line in robot_lines]
        hosts.sh("multicast-off")
        robot_env.update(exports(b["env-static-robot"]))
        ws_env.update(exports(b["env-static-ws"]))
        # the viewer is Cyclone DDS, which has a peer list of its own: only RustDDS nodes here
        ws_lines = [line for line in ws_lines if not line.startswith("two_host_viewer.py")]
    controller_line = next(line for line in robot_lines if line.startswith("controller "))
    plant_line = next(line for line in robot_lines if line.startswith("plant_sim "))

    run = Run()
    run.controller_on = controller_on
    procs = {}
    for line in ws_lines:
        p = hosts.start("ws", line, ws_env)
        procs[p.name] = p
    assert procs["recorder"].wait_line("balancebot-ready recorder", DISCOVERY_TIMEOUT_S), "recorder not ready"
    viewer = procs.get("two_host_viewer")
    if viewer:
        assert viewer.wait_line("viewer-ready", DISCOVERY_TIMEOUT_S), "viewer not ready"
    procs["plant_sim"] = hosts.start("robot", plant_line, {**robot_env, **loop_env})
    started = time.time()
    run.plant_started_wall = started
    seen = viewer.wait_line("viewer-first-state", DISCOVERY_TIMEOUT_S) if viewer else None
    run.viewer_discovery_s = None if seen is None else seen - started
    time.sleep(1.5 if seen else 5.0)  # the recorder is on the viewer's host: give it as long again
    procs["controller"] = hosts.start("robot" if controller_on == "robot" else "ws", controller_line,
                                      {**(robot_env if controller_on == "robot" else ws_env), **loop_env})
    connected = procs["plant_sim"].wait_line("balancebot-ready plant_sim", DISCOVERY_TIMEOUT_S)
    assert connected, f"the loop never connected:\n{procs['plant_sim'].stderr()}\n{procs['controller'].stderr()}"
    run.connected_wall = connected
    tx0, t0 = tx_bytes(hosts), time.time()
    time.sleep(clean_s)
    run.telemetry_bit_s = (tx_bytes(hosts) - tx0) * 8 / (time.time() - t0)
    run.windows = []
    for name, on_block, off_block, seconds, settle_s, extra in faults:
        on = hosts.sh(on_block, **extra)
        time.sleep(seconds)
        off = hosts.sh(off_block, **extra)
        run.windows.append({"name": name, "on": on, "off": off, "settle_s": settle_s})
        time.sleep(settle_s)

    run.exit = {}
    for name in ("plant_sim", "controller", "disturbance", "two_host_viewer", "recorder"):
        if name in procs:
            run.exit[name] = procs[name].stop()
    run.left = hosts.namespace_pids()
    run.procs = procs

    run.rows = read_rows(hosts.dir / "plant.csv")
    run.plant_timing = timing_line(procs["plant_sim"])
    run.controller_timing = timing_line(procs["controller"])
    run.viewer = json.loads((hosts.dir / "viewer.json").read_text()) if viewer else {"count": None, "gaps": []}
    bag = hosts.dir / "bag"
    run.bag_states, run.bag_commands, run.bag_imus, run.bag_counts = read_bag(bag)
    info = subprocess.run([str(BIN_DIR / "balancebot"), *shlex.split(block_lines(b["after"])[0])[1:]],
                          cwd=hosts.dir, capture_output=True, text=True)
    assert info.returncode == 0, info.stderr
    run.bag_info = bag_info_counts(info.stdout)
    analyze = subprocess.run([str(BIN_DIR / "balancebot"), *shlex.split(block_lines(b["after"])[1])[1:]],
                             cwd=hosts.dir, capture_output=True, text=True)
    run.analyze = analyze

    # plant time → wall: a state's stamp is the system time at the first command + plant time
    by_state = {}
    in_bag = Counter()
    for stamp, log, x, theta in run.bag_states:
        by_state.setdefault((x, theta), (stamp, log))
        in_bag[(x, theta)] += 1
    run.row_in_bag = [(r[1], r[3]) in by_state for r in run.rows]
    # Only states that occur once in the CSV and once in the bag pair a row with its stamp: a
    # robot lying fallen repeats one (x, θ) for many seconds, and matching those rows to the
    # first stamp of that state moved the median by 1.2 s after a 30 s partition (the window
    # analysis then judged rows from before the fault).
    in_csv = Counter((r[1], r[3]) for r in run.rows)
    offsets = [by_state[(r[1], r[3])][0] - r[0] for r in run.rows[1:]
               if in_csv[(r[1], r[3])] == 1 and in_bag.get((r[1], r[3])) == 1]
    run.offset = sorted(offsets)[len(offsets) // 2] if offsets else connected
    run.by_state = by_state
    return run


def assert_clean_exit(run: Run):
    bad = {name: code for name, code in run.exit.items() if code != (0, False)}
    assert not bad, f"(exit code, killed) of nodes that did not stop cleanly: {bad}"
    assert not run.left, f"processes left in the namespaces after the nodes stopped: {run.left}"


def assert_bag_whole(run: Run):
    """The bag reads back with every CRC right, and `bag info` counts what is in it."""
    for topic, n in run.bag_counts.items():
        assert run.bag_info.get(topic) == n, f"{topic}: bag info {run.bag_info.get(topic)}, read {n}"
    assert all(n == 0 for t, n in run.bag_info.items() if t not in run.bag_counts), run.bag_info


def window_rows(run: Run, lo_wall: float, hi_wall: float) -> list[int]:
    return [i for i, r in enumerate(run.rows) if lo_wall <= r[0] + run.offset < hi_wall]


def analyse_window(run: Run, w: dict) -> dict:
    """The figures of fault window `w` (from its start to the end of its settling time)."""
    on_wall, off_wall = w["on"][0], w["off"][1]
    end_wall = off_wall + w["settle_s"]
    idx = window_rows(run, on_wall, end_wall)
    rows = [run.rows[i] for i in idx]
    out = {
        "fault": w["name"],
        "on_wall_s": round(on_wall, 4),
        "on_plant_s": round(on_wall - run.offset, 4),
        "seconds": round(w["off"][0] - w["on"][1], 3),
        "rows": len(rows),
        "states_lost_by_bag": sum(1 for i in idx if not run.row_in_bag[i]),
        # best-effort: one imu per row, stamped as its state (what a loss costs unrepaired)
        "imus_lost_by_bag": len(rows) - sum(1 for st in run.bag_imus if on_wall <= st < end_wall),
        "max_abs_tilt_rad": max((abs(r[3]) for r in rows), default=None),
    }
    gaps = [(a, b) for a, b in run.viewer["gaps"] if b > on_wall and a < end_wall]
    out["viewer_gaps_s"] = [round(b - a, 3) for a, b in gaps]
    # the first /state at the workstation after the fault ended
    after = [g for g in gaps if g[1] >= off_wall]
    last = run.viewer.get("last_wall_s")
    if last is None or last < off_wall:
        out["viewer_resumed_after_s"] = None  # nothing reached the viewer after the fault
    else:
        out["viewer_resumed_after_s"] = round(after[0][1] - off_wall, 3) if after else 0.0
    logs = sorted(log for _s, log, _x, _t in run.bag_states if log >= off_wall)
    out["recorder_resumed_after_s"] = round(logs[0] - off_wall, 3) if logs else None
    # 0 V rows: the plant's watchdog (a controller never commands exactly 0 V to a moving robot)
    # 0 V rows: the plant's watchdog, or the controller's own stale-state cutoff (a controller
    # never commands exactly 0 V to a robot that is not exactly upright)
    zero = [i for i in idx if run.rows[i][5] == 0.0 and abs(run.rows[i][3]) > 0.0]
    out["zero_volt_rows"] = len(zero)
    if idx and run.controller_on == "ws" and w["off"][0] - w["on"][1] > 2 * COMMAND_TIMEOUT_S:
        # the watchdog must have zeroed the motors by this row; where the run of 0 V rows
        # holding it began is when it did, counted from the last command the plant applied
        # (on_wall: before the fault's command; it took effect by the time that returned)
        out["fault_command_s"] = round(w["on"][1] - on_wall, 4)
        probe_wall = w["on"][1] + COMMAND_TIMEOUT_S + 0.02
        probe = next((i for i in idx if run.rows[i][0] + run.offset >= probe_wall), None)
        out["zero_at_timeout_plus_20ms"] = probe is not None and run.rows[probe][5] == 0.0
        if out["zero_at_timeout_plus_20ms"]:
            j = probe
            while j > 0 and run.rows[j - 1][5] == 0.0:
                j -= 1
            onset_wall = run.rows[j][0] + run.offset
            out["zero_volt_from_s_after_fault"] = round(onset_wall - on_wall, 4)
            v_last = run.rows[j - 1][5]
            # a command's stamp is that of the state it answered: it reached the plant after it
            sent = [stamp for stamp, _log, v in run.bag_commands if v == v_last]
            if sent:
                # less than the timeout: a 0 V of the controller's own (its state went stale
                # first) reached the plant before the partition, and the watchdog held it
                out["zero_volt_after_last_command_s"] = round(onset_wall - sent[-1], 4)
            later = [i for i in idx if i > j and run.rows[i][5] != 0.0 and run.rows[i][0] + run.offset >= off_wall]
            out["control_resumed_after_s"] = round(run.rows[later[0]][0] + run.offset - off_wall, 3) if later else None
    fell = [r for r in run.rows if r[0] + run.offset >= on_wall and abs(r[3]) >= FALL_RAD]
    out["fell_at_s_after_fault"] = round(fell[0][0] + run.offset - on_wall, 3) if fell else None
    tail = [abs(r[3]) for r in rows[-500:]]
    out["outcome"] = "fell" if fell else ("caught" if tail and max(tail) < UPRIGHT_RAD else "tilted")
    return out


def report(request, figures: dict):
    text = json.dumps(figures, indent=1, default=str)
    print(f"\n{request.node.name}: {text}")
    folder = os.environ.get("BALANCEBOT_TWO_HOSTS_OUT")
    if folder:
        pathlib.Path(folder).mkdir(parents=True, exist_ok=True)
        (pathlib.Path(folder) / f"{request.node.name}.json").write_text(text)


def summary(run: Run) -> dict:
    t = run.plant_timing
    state = next(p for p in t["publishers"] if p["topic"] == "state")
    c = run.controller_timing
    command = next(p for p in c["publishers"] if p["topic"] == "voltage_command")
    return {
        "controller_on": run.controller_on,
        "viewer_discovery_s": run.viewer_discovery_s,
        "plant_cycles": t["cycles"],
        "plant_missed": t["missed"],
        "rows": len(run.rows),
        "state_publishes": state["calls"],
        "state_dropped_by_plant": state["dropped"],
        "state_renewed": state.get("renewed", 0),
        "state_longest_renewal_ms": state.get("longest_renewal_us", 0.0) / 1e3,
        "longest_publish_ms": max(p["longest_us"] for p in t["publishers"]) / 1e3,
        "longest_waited_in_dds_ms": max(p["longest_blocked_us"] for p in t["publishers"]) / 1e3,
        "controller": {
            "answers": c["cycles"],
            "missed": c["missed"],
            "voltage_command_dropped": command["dropped"],
            "voltage_command_renewed": command.get("renewed", 0),
            "longest_renewal_ms": command.get("longest_renewal_us", 0.0) / 1e3,
            "longest_publish_ms": max(p["longest_us"] for p in c["publishers"]) / 1e3,
            "longest_waited_in_dds_ms": max(p["longest_blocked_us"] for p in c["publishers"]) / 1e3,
        },
        "bag_info": run.bag_info,
        "rows_missing_from_bag": run.row_in_bag.count(False),
        "viewer_states": run.viewer["count"],
        "telemetry_kbit_s_clean": round(run.telemetry_bit_s / 1e3),
        "max_abs_tilt_rad": max(abs(r[3]) for r in run.rows),
        "load_average_1min_at_end": os.getloadavg()[0],
    }


def machine_fall(run: Run, before_wall: float | None = None, zeros_count: bool = True) -> str | None:
    """Why a fall (|tilt| ≥ UPRIGHT_RAD, before `before_wall` if given) was the machine's doing,
    not the link's: a gap ≥ 20 ms in the plant's loop, > 1 % missed deadlines, or (when
    `zeros_count`: rows on which no fault was on the link) 0 V rows before it (the controller's
    stale-state cutoff or the plant's watchdog). None when the robot stayed up, and when it fell
    without any of these (a failure)."""
    rows = [r for r in run.rows if before_wall is None or r[0] + run.offset < before_wall]
    fall = next((i for i, r in enumerate(rows) if abs(r[3]) >= UPRIGHT_RAD), None)
    if fall is None:
        return None
    zeros = sum(1 for r in rows[:fall] if r[5] == 0.0 and r[3] != 0.0)
    gap = max((b[0] - a[0] for a, b in zip(rows[:fall], rows[1:fall + 1])), default=0.0)
    t = run.plant_timing
    if (zeros and zeros_count) or gap >= 0.02 or t["missed"] > 0.01 * t["cycles"]:
        return (f"fell at t = {rows[fall][0]:.3f} s after {zeros} 0 V rows, longest loop gap "
                f"{gap * 1e3:.0f} ms, {t['missed']} of {t['cycles']} deadlines missed (load {os.getloadavg()[0]:.1f})")
    return None


def until_conclusive(hosts: TwoHosts, make_run, before=lambda run: None, attempts: int = 3,
                     zeros_count: bool = True):
    """Runs `make_run` until its robot did not fall for the machine's reasons (see
    [`machine_fall`]; a loaded 2-core machine now and then starves the 1 kHz loops), at most
    `attempts` times; returns the run and the reasons of the attempts that were repeated."""
    base, reasons = hosts.dir, []
    for n in range(attempts):
        hosts.dir = base / f"attempt-{n}"
        hosts.dir.mkdir()
        run = make_run()
        why = machine_fall(run, before(run), zeros_count)
        if why is None:
            return run, reasons
        print(f"attempt {n + 1} inconclusive: {why}")
        reasons.append(why)
    pytest.fail(f"none of {attempts} attempts was conclusive:\n" + "\n".join(reasons))


# --------------------------------------------------------------------------------------------
# tests


def test_subnet_discovery_over_the_link_records_every_state(hosts, request):
    run, retried = until_conclusive(hosts, lambda: run_two_hosts(hosts, clean_s=6.0))
    figures = {**summary(run), "inconclusive_attempts": retried}
    report(request, figures)
    assert_clean_exit(run)
    assert len(run.rows) > 4000, f"only {len(run.rows)} rows in 6 s"
    assert figures["max_abs_tilt_rad"] < UPRIGHT_RAD, "the robot did not balance"
    assert figures["state_dropped_by_plant"] == 0
    missing = [r[0] for r, ok in zip(run.rows, run.row_in_bag) if not ok]
    assert not missing, f"{len(missing)} of {len(run.rows)} states not in the bag, first at t = {missing[:5]}"
    assert_bag_whole(run)
    assert run.bag_info["/state"] >= len(run.rows)
    assert run.viewer["count"] >= len(run.rows), "the Cyclone viewer missed states"
    assert run.analyze.returncode == 0, run.analyze.stderr
    # analyze's θ metrics against the bag as mcap read it: every /state, and its extremes
    theta = next(m for m in json.loads(run.analyze.stdout) if m["signal"] == "theta")
    assert theta["sample_count"] == run.bag_info["/state"], theta
    tilts = [tilt for _s, _l, _x, tilt in run.bag_states]
    assert (theta["lower_limit"], theta["upper_limit"]) == (min(tilts), max(tilts)), theta


def nft_dropped(hosts: TwoHosts, host: str, table: str) -> int:
    """Packets counted by the rules of nftables `table` in `host`'s namespace."""
    ns = hosts.vars["ROBOT" if host == "robot" else "WS"]
    out = subprocess.run(["ip", "netns", "exec", ns, "nft", "-j", "list", "table", "inet", table],
                         capture_output=True, text=True, check=True).stdout
    return sum(e["counter"]["packets"] for item in json.loads(out)["nftables"] if "rule" in item
               for e in item["rule"]["expr"] if "counter" in e)


def test_static_peers_over_a_link_without_multicast(hosts, request):
    run, retried = until_conclusive(hosts, lambda: run_two_hosts(hosts, static_peers=True, clean_s=4.0))
    first_log = min((log for _s, log, _x, _t in run.bag_states), default=None)
    figures = {**summary(run), "inconclusive_attempts": retried,
               # multicast of the other host that reached this one and was dropped (its input hook)
               "multicast_dropped_packets": {h: nft_dropped(hosts, h, "bbnomcast") for h in ("robot", "ws")},
               "recorder_first_state_after_plant_start_s":
                   None if first_log is None else round(first_log - run.plant_started_wall, 3)}
    report(request, figures)
    assert_clean_exit(run)
    assert figures["max_abs_tilt_rad"] < UPRIGHT_RAD  # plant and controller meet on 127.0.0.1
    assert_bag_whole(run)
    assert len(run.rows) > 2500, f"only {len(run.rows)} rows in 4 s"
    for host, dropped in figures["multicast_dropped_packets"].items():
        assert dropped > 0, f"{host}: no multicast from the other host was dropped: the test did not block it"
    missing = run.row_in_bag.count(False)
    assert missing == 0, (f"static peers: {missing} of {len(run.rows)} states missing from the bag "
                          f"(bag: {run.bag_info}); with the relay off (BALANCEBOT_STATIC_PEERS_RELAY=off) "
                          f"the hosts never meet")
    assert run.bag_info["/state"] >= len(run.rows)
    # the controller met the workstation too (its own relay: it started 5 s after plant_sim)
    assert run.bag_info["/voltage_command"] > 0, run.bag_info
    robot_err = run.procs["plant_sim"].stderr()
    assert "ROS_STATIC_PEERS" not in robot_err, robot_err[-2000:]  # no warning from the relay


def test_a_static_peer_that_is_down_costs_the_robot_nothing(hosts):
    """The robot's nodes with static peers that never answer: 192.0.2.99 on the link (no such
    host: ARP fails, sends vanish) and 198.51.100.7 (no route: every send fails at once). The
    loop connects, balances, stops within the grace period and logs at most a few lines about
    the peers (warnings are throttled)."""
    env = {**exports(hosts.blocks["env-subnet"]), "ROS_STATIC_PEERS": "192.0.2.99;198.51.100.7"}
    lines = block_lines(hosts.blocks["robot"])
    plant = hosts.start("robot", next(line for line in lines if line.startswith("plant_sim ")), env)
    controller = hosts.start("robot", next(line for line in lines if line.startswith("controller ")), env)
    assert plant.wait_line("balancebot-ready plant_sim", DISCOVERY_TIMEOUT_S), plant.stderr()
    time.sleep(12.0)  # longer than one LOG_PERIOD (10 s) of the relay's throttle
    exits = {p.name: p.stop() for p in (controller, plant)}
    assert exits == {"controller": (0, False), "plant_sim": (0, False)}, (exits, plant.stderr(), controller.stderr())
    rows = read_rows(hosts.dir / "plant.csv")
    assert len(rows) > 8000, f"only {len(rows)} rows in 12 s"
    assert max(abs(r[3]) for r in rows) < UPRIGHT_RAD
    for proc in (plant, controller):
        peer_lines = [line for line in proc.stderr().splitlines() if "ROS_STATIC_PEERS" in line]
        assert 1 <= len(peer_lines) <= 3, f"{proc.name}: {peer_lines}"


LOSS_10 = ("loss 10 %", "loss-on", "loss-off", 4.0, 2.0, {"LOSS": "10"})
LOSS_1 = ("loss 1 %", "loss-on", "loss-off", 5.0, 2.0, {"LOSS": "1"})
CAP = (f"cap {CAP_RATE}", "cap-on", "cap-off", 4.0, 2.0, {"RATE": CAP_RATE})
PARTITION_2 = ("partition 2 s", "partition-on", "partition-off", 2.0, 4.0, {})
PARTITION_30 = ("partition 30 s", "partition-on", "partition-off", 30.0, 10.0, {})
LINK_DOWN_2 = ("link down 2 s", "linkdown-on", "linkdown-off", 2.0, 4.0, {})


def test_faults_with_the_controller_on_the_robot(hosts, request):
    """All faults in one run, one after another: the robot must stay up through all of them."""
    plan = (LOSS_1, LOSS_10, CAP, PARTITION_2, LINK_DOWN_2, PARTITION_30)
    # a fall after 0 V rows is no excuse here: on the robot, only the link changed
    run, retried = until_conclusive(hosts, lambda: run_two_hosts(hosts, controller_on="robot", faults=plan),
                                    zeros_count=False)
    windows = [analyse_window(run, w) for w in run.windows]
    figures = {**summary(run), "inconclusive_attempts": retried, "windows": windows}
    report(request, figures)
    assert_clean_exit(run)
    assert run.telemetry_bit_s > 1e6, f"telemetry {run.telemetry_bit_s:.0f} bit/s: the cap is not below it"
    assert figures["max_abs_tilt_rad"] < UPRIGHT_RAD, "the robot fell with its controller on board"
    assert figures["state_dropped_by_plant"] == 0, figures
    assert figures["controller"]["voltage_command_dropped"] == 0, figures
    # the recorder is a window (env-loop: 10,000 samples, 10 s) behind in the 30 s partition:
    # both writers replaced
    assert figures["state_renewed"] >= 1 and figures["controller"]["voltage_command_renewed"] >= 1, figures
    waited = max(figures["longest_waited_in_dds_ms"], figures["controller"]["longest_waited_in_dds_ms"])
    assert waited < READER_WAIT_MS, f"a publish on the robot waited {waited} ms inside DDS"
    assert_bag_whole(run)
    for w in windows:
        resumed = w["recorder_resumed_after_s"]
        assert resumed is not None and resumed < 15.0, f"{w['fault']}: the recorder did not get /state again"


WS_FAULTS = [LOSS_10, CAP, PARTITION_2, LOSS_1, LINK_DOWN_2, PARTITION_30]


@pytest.mark.parametrize("fault", WS_FAULTS, ids=[f[0].replace(" ", "").replace("%", "pc") for f in WS_FAULTS])
def test_a_fault_with_the_controller_on_the_workstation(hosts, request, fault):
    """One fault per run (a robot that fell stays down): the watchdog, and caught or fell."""
    run, retried = until_conclusive(
        hosts, lambda: run_two_hosts(hosts, controller_on="ws", faults=(fault,), clean_s=3.0),
        lambda run: run.windows[0]["on"][0])
    (window,) = [analyse_window(run, w) for w in run.windows]
    figures = {**summary(run), "inconclusive_attempts": retried, "window": window}
    report(request, figures)
    assert_clean_exit(run)
    clean = [r for r in run.rows if r[0] + run.offset < run.windows[0]["on"][0]]
    assert max(abs(r[3]) for r in clean) < UPRIGHT_RAD, "no balance across the link even without a fault"
    assert_bag_whole(run)
    if fault[1] in ("partition-on", "linkdown-on"):
        assert window["zero_at_timeout_plus_20ms"], \
            f"the plant still drove the motors {COMMAND_TIMEOUT_S + 0.02} s after the partition began"
        assert window["zero_volt_from_s_after_fault"] <= window["fault_command_s"] + COMMAND_TIMEOUT_S + 0.015, window
        after = window.get("zero_volt_after_last_command_s")
        assert after is not None, "the last command the plant applied is not in the bag"
        # the timeout after the last command the plant got (its stamp: the state it answered,
        # so + the loop's latency state → controller → plant), within a period and jitter
        # (less: the controller's own 0 V came first, and the watchdog held it)
        assert after <= COMMAND_TIMEOUT_S + 0.015, after
        assert window["recorder_resumed_after_s"] is not None and window["recorder_resumed_after_s"] < 15.0
