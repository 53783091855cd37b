//! Recording and replay over real DDS (loopback): what the recorder writes during
//! `balancebot run` is the run (the plant's trajectory, one command per period, the same
//! metrics as `balancebot sim`); a SIGKILLed recording is recovered up to its last flushed
//! chunk; and replaying a recorded run's inputs into a fresh controller reproduces its
//! commands bit for bit.
//!
//! Needs the release binaries (`cargo build --release --workspace --bins`); bags are read
//! through `bag_dump` (recorder_node), one message per line. Every test has its own
//! ROS_DOMAIN_ID, and discovery stays on loopback.

use balancebot_e2e::bin_dir;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BINARIES: [&str; 7] = [
    "balancebot",
    "plant_sim",
    "controller",
    "disturbance",
    "recorder",
    "bag_play",
    "bag_dump",
];

fn binary(name: &str) -> PathBuf {
    for node in BINARIES {
        assert!(
            bin_dir().join(node).exists(),
            "{} missing: run `cargo build --release --workspace --bins` first",
            bin_dir().join(node).display()
        );
    }
    bin_dir().join(name)
}

/// A command of `name` on loopback in `domain` (every binary checked first, with the build
/// command in the message).
fn command(name: &str, domain: u16) -> Command {
    binary(name);
    balancebot_e2e::loopback_command(name, domain)
}

fn run_ok(mut command: Command, what: &str) -> Output {
    let out = command.output().expect("process starts");
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "balancebot-recording-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// One message of a bag as `bag_dump` prints it.
#[derive(Clone, Debug)]
struct Message {
    topic: String,
    log_time: u64,
    data: String,
    /// StateEstimate: stamp, position, velocity, tilt, tilt_rate; VoltageCommand: stamp,
    /// voltage.
    fields: Vec<f64>,
    stamp_ns: Option<i64>,
}

/// The messages of a bag and whether it was read to its end (false: cut, e.g. killed).
fn dump(bag: &Path, topics: &[&str]) -> (Vec<Message>, bool) {
    let mut command = Command::new(binary("bag_dump"));
    command.arg(bag);
    if !topics.is_empty() {
        command.arg("--topics").args(topics);
    }
    let out = command.output().expect("bag_dump starts");
    let text = String::from_utf8(out.stdout).unwrap();
    let mut messages = Vec::new();
    let mut complete = None;
    for line in text.lines() {
        let columns: Vec<&str> = line.split('\t').collect();
        if columns[0] == "end" {
            let count: usize = columns[2].parse().unwrap();
            assert_eq!(count, messages.len());
            complete = Some(columns[1] == "complete");
            continue;
        }
        let stamp_ns = columns.get(4).and_then(|s| s.parse().ok());
        let fields = columns
            .iter()
            .skip(5)
            .filter_map(|v| v.parse::<f64>().ok())
            .collect();
        messages.push(Message {
            topic: columns[0].to_string(),
            log_time: columns[1].parse().unwrap(),
            data: columns[3].to_string(),
            fields,
            stamp_ns,
        });
    }
    let complete = complete.unwrap_or_else(|| {
        panic!(
            "bag_dump {} printed no end line: {}",
            bag.display(),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (messages, complete)
}

/// The first message of each header stamp, in stamp order (re-sent samples repeat a stamp).
fn by_stamp(messages: &[Message]) -> BTreeMap<i64, Message> {
    let mut unique = BTreeMap::new();
    for message in messages {
        let stamp = message.stamp_ns.expect("a stamped message");
        let first = unique.entry(stamp).or_insert_with(|| message.clone());
        // a re-sent sample is the same sample
        assert_eq!(
            first.data, message.data,
            "two samples stamped {stamp} differ"
        );
    }
    unique
}

/// `topic → (type, schema text)` of a bag, from `bag_dump --schemas`.
fn schemas(bag: &Path) -> BTreeMap<String, (String, String)> {
    let out = Command::new(binary("bag_dump"))
        .arg(bag)
        .arg("--schemas")
        .output()
        .expect("bag_dump starts");
    assert!(out.status.success(), "bag_dump --schemas {}", bag.display());
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|line| {
            let columns: Vec<&str> = line.splitn(4, '\t').collect();
            assert_eq!(columns[0], "schema", "{line}");
            (
                columns[1].to_string(),
                (columns[2].to_string(), columns[3].to_string()),
            )
        })
        .collect()
}

fn csv_rows(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// `(signal, metric) → value` of `balancebot analyze --format csv`
/// (columns bag,controller,signal,units,metric,value).
fn metric_table(csv: &str) -> BTreeMap<(String, String), f64> {
    let mut table = BTreeMap::new();
    for line in csv.lines().skip(1) {
        let columns: Vec<&str> = line.split(',').collect();
        if let [_, _, signal, _, metric, value] = columns[..]
            && let Ok(value) = value.parse::<f64>()
        {
            table.insert((signal.to_string(), metric.to_string()), value);
        }
    }
    table
}

fn lockstep_run(dir: &Path, domain: u16) -> (PathBuf, PathBuf, PathBuf) {
    let bag = dir.join("bag");
    let run_dir = dir.join("run");
    let csv = dir.join("trajectory.csv");
    let mut run = command("balancebot", domain);
    run.args([
        "run",
        "--controller",
        "lqr",
        "--time",
        "lockstep",
        "--scenario",
        "paper-impulse",
        "--param",
        "balancebot.duration_s:=3",
        "--discovery-timeout-s",
        "60",
    ])
    .arg("--run-dir")
    .arg(&run_dir)
    .arg("--bag")
    .arg(&bag)
    .arg("--output-csv")
    .arg(&csv);
    let out = run_ok(run, "balancebot run --time lockstep");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("balancebot run: bag {}", bag.display())),
        "the launcher prints the bag path:\n{stderr}"
    );
    assert!(bag.join("metadata.yaml").exists() && bag.join("bag_0.mcap").exists());
    (bag, run_dir, csv)
}

/// `balancebot sim --bag` of the scenario [`lockstep_run`] runs over DDS (LQR, paper impulse,
/// 3 s), in process: `dir/sim-bag`.
fn sim_bag_of_the_lockstep_run(dir: &Path, domain: u16) -> PathBuf {
    let sim_bag = dir.join("sim-bag");
    let mut sim = command("balancebot", domain);
    sim.args([
        "sim",
        "--controller",
        "lqr",
        "--scenario",
        "paper-impulse",
        "--param",
        "balancebot.duration_s:=3",
        "--bag",
    ])
    .arg(&sim_bag)
    .stdout(Stdio::null());
    run_ok(sim, "balancebot sim --bag");
    sim_bag
}

#[test]
fn lockstep_run_bag_is_the_trajectory_and_gives_the_sim_metrics() {
    let dir = scratch("lockstep");
    let (bag, _run_dir, csv) = lockstep_run(&dir, 71);
    let rows = csv_rows(&csv);
    let (states, complete) = dump(&bag, &["/state"]);
    assert!(complete);
    let states = by_stamp(&states);
    assert_eq!(states.len(), rows.len(), "one /state per trajectory row");
    // the control period of the run, 1 ms
    let period_ns = 1_000_000;
    let mut clock_log_times = 0;
    for (row, (stamp, state)) in rows.iter().zip(&states) {
        assert_eq!((row[0] * 1e9).round() as i64, *stamp);
        // t, x, ẋ, θ, θ̇ exactly as the plant wrote them
        assert_eq!(&state.fields[..], &row[1..5], "state at {stamp} ns");
        // recorded under sim time: log time is the newest /clock received. plant_sim publishes
        // a period's state just before its clock, so that is the state's own stamp or the
        // period before (separate DDS writers: arrival order across topics is not guaranteed,
        // and best-effort /clock samples can be lost, hence the bound and the 90 %)
        let lag_ns = *stamp - state.log_time as i64;
        assert!(
            (0..=10_000_000).contains(&lag_ns),
            "state stamped {stamp} ns logged at {} ns",
            state.log_time
        );
        clock_log_times += usize::from(lag_ns == 0 || lag_ns == period_ns);
    }
    assert!(
        clock_log_times * 10 >= states.len() * 9,
        "only {clock_log_times} of {} states logged at their own or the previous period's clock",
        states.len()
    );
    let (commands, _) = dump(&bag, &["/voltage_command"]);
    let commands = by_stamp(&commands);
    let periods = (3.0_f64 / 0.001).round() as usize;
    let applied = commands.keys().filter(|&&t| t < 3_000_000_000).count();
    assert_eq!(applied, periods, "one command per period");
    // and the controller also answered the final state, which no period applies
    assert!(commands.keys().eq(states.keys()), "one command per state");

    let analyze = run_ok(
        {
            let mut c = command("balancebot", 71);
            c.args(["analyze", "--format", "csv"]).arg(&bag);
            c
        },
        "balancebot analyze",
    );
    let sim_bag = sim_bag_of_the_lockstep_run(&dir, 71);
    let sim_analyze = run_ok(
        {
            let mut c = command("balancebot", 71);
            c.args(["analyze", "--format", "csv"]).arg(&sim_bag);
            c
        },
        "balancebot analyze (sim bag)",
    );
    let recorded = metric_table(&String::from_utf8_lossy(&analyze.stdout));
    let expected = metric_table(&String::from_utf8_lossy(&sim_analyze.stdout));
    let tilt: Vec<_> = expected.keys().filter(|(s, _)| s == "theta").collect();
    assert!(!tilt.is_empty(), "analyze printed tilt metrics");
    for key in tilt {
        let (a, b) = (recorded[key], expected[key]);
        assert!((a - b).abs() <= 1e-9, "{key:?}: recorded {a} vs sim {b}");
    }
}

#[test]
fn sim_bag_holds_the_recorded_types_schemas_and_bytes() {
    let dir = scratch("sim-vs-recorded");
    let (bag, _run_dir, _csv) = lockstep_run(&dir, 160);
    let sim_bag = sim_bag_of_the_lockstep_run(&dir, 160);
    // `sim --bag` writes what the recorder writes from DDS: per topic the same type and the
    // same schema text, and for a stamp both hold, the same CDR bytes (the lockstep run is the
    // in-process run, so the messages are the same messages)
    let recorded_schemas = schemas(&bag);
    let sim_schemas = schemas(&sim_bag);
    for topic in ["/state", "/voltage_command", "/disturbance"] {
        assert!(sim_schemas.contains_key(topic), "sim bag lacks {topic}");
        assert_eq!(
            sim_schemas.get(topic),
            recorded_schemas.get(topic),
            "{topic}: type or schema text differ"
        );
        let recorded = by_stamp(&dump(&bag, &[topic]).0);
        let simulated = by_stamp(&dump(&sim_bag, &[topic]).0);
        assert_eq!(simulated.len(), 3001, "{topic}: one message per sample");
        let mut both = 0;
        for (stamp, message) in &simulated {
            if let Some(twin) = recorded.get(stamp) {
                assert_eq!(twin.data, message.data, "{topic} stamped {stamp} ns");
                both += 1;
            }
        }
        // the recording may miss a few samples under load; those it has must be identical
        assert!(
            both * 2 >= simulated.len(),
            "{topic}: only {both} of {} sim stamps were recorded",
            simulated.len()
        );
        eprintln!("{topic}: {both} messages byte-identical");
    }
}

fn wait_for_line(child: &mut Child, prefix: &str, timeout: Duration) -> Vec<String> {
    let stdout = child.stdout.take().expect("piped stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + timeout;
    let mut lines = Vec::new();
    while Instant::now() < deadline {
        if let Ok(line) = rx.recv_timeout(Duration::from_millis(50)) {
            let done = line.starts_with(prefix);
            lines.push(line);
            if done {
                // keep draining so the process never writes into a closed pipe
                std::thread::spawn(move || while rx.recv().is_ok() {});
                return lines;
            }
        }
    }
    panic!("no line starting with {prefix:?} within {timeout:?}; got {lines:?}");
}

fn recorder(domain: u16, bag: &Path, extra: &[&str]) -> Child {
    let mut recorder = command("recorder", domain);
    recorder
        .arg("--ros-args")
        .arg("-p")
        .arg(format!("run.bag_path:={}", bag.display()))
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null());
    let mut child = recorder.spawn().expect("recorder starts");
    wait_for_line(&mut child, "balancebot-ready", Duration::from_secs(20));
    child
}

fn interrupt(child: &mut Child) {
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "exit after SIGINT: {status}");
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    panic!("did not stop within 20 s of SIGINT");
}

#[test]
fn killed_recording_is_recovered_up_to_its_last_flushed_chunk() {
    let dir = scratch("killed");
    let bag = dir.join("killed");
    // a short flush interval, so that a kill 2.5 s in leaves several complete chunks
    let mut recorder = recorder(72, &bag, &["-p", "run.flush_interval_s:=0.2"]);
    let mut run = command("balancebot", 72);
    run.args([
        "run",
        "--no-record",
        "--time",
        "realtime",
        "--param",
        "balancebot.duration_s:=5",
        "--discovery-timeout-s",
        "60",
    ])
    .arg("--run-dir")
    .arg(dir.join("run"))
    .stdout(Stdio::null())
    .stderr(Stdio::null());
    let mut launcher = run.spawn().expect("balancebot run starts");
    std::thread::sleep(Duration::from_millis(3500));
    recorder.kill().unwrap(); // SIGKILL: no chance to finish the bag
    recorder.wait().unwrap();
    let _ = launcher.wait();
    assert!(
        !bag.join("metadata.yaml").exists(),
        "a killed recorder finished nothing"
    );

    let file = bag.join("killed_0.mcap");
    let (kept, complete) = dump(&file, &[]);
    assert!(!complete, "the killed file ends in a cut");
    assert!(
        kept.len() > 1000,
        "2.5 s of a 1 kHz run in flushed chunks, got {}",
        kept.len()
    );
    let recovered = dir.join("recovered");
    let mut recover = command("balancebot", 72);
    recover
        .args(["bag", "recover"])
        .arg(&bag)
        .arg("--output")
        .arg(&recovered);
    run_ok(recover, "balancebot bag recover");
    let (again, complete) = dump(&recovered, &[]);
    assert!(complete, "the recovered bag is whole");
    assert_eq!(again.len(), kept.len(), "every flushed message is kept");
    for (a, b) in kept.iter().zip(&again) {
        assert_eq!(
            (&a.topic, a.log_time, &a.data),
            (&b.topic, b.log_time, &b.data)
        );
    }
    eprintln!("killed recording: {} messages recovered", again.len());
}

#[test]
fn replayed_inputs_reproduce_the_recorded_commands_bit_for_bit() {
    let dir = scratch("replay");
    let (bag, run_dir, _csv) = lockstep_run(&dir, 73);
    let answers = dir.join("answers");
    let mut recorder = recorder(74, &answers, &["-p", "topics:=[voltage_command]"]);
    let mut controller = command("controller", 74);
    controller
        .arg("--ros-args")
        .arg("--params-file")
        .arg(run_dir.join("controller.params.yaml"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let mut controller = controller.spawn().expect("controller starts");
    // let the recorder and the controller match before any input flows
    std::thread::sleep(Duration::from_secs(2));
    let mut replay = command("balancebot", 74);
    replay
        .arg("replay")
        .arg(&bag)
        .args([
            "--topics",
            "/state",
            "/disturbance",
            "--wait-for-subscribers-s",
            "30",
            "--lockstep",
        ])
        .stdout(Stdio::null());
    run_ok(replay, "balancebot replay");
    std::thread::sleep(Duration::from_millis(500));
    interrupt(&mut controller);
    interrupt(&mut recorder);

    let recorded = by_stamp(&dump(&bag, &["/voltage_command"]).0);
    let replayed = by_stamp(&dump(&answers, &["/voltage_command"]).0);
    assert_eq!(
        replayed.len(),
        recorded.len(),
        "one answer per replayed state"
    );
    for ((stamp, a), (_, b)) in recorded.iter().zip(&replayed) {
        assert_eq!(a.stamp_ns, b.stamp_ns);
        assert_eq!(a.data, b.data, "command stamped {stamp} ns");
    }
}
