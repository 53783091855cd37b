//! End-to-end lockstep: the real `plant_sim` binary against a constant-gain controller that
//! this test runs over DDS, compared with `balancebot::runner` run in-process.
//!
//! All DDS stays on loopback (`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`), on a domain and in a
//! namespace of this test's own, so parallel test runs on the machine do not hear each other.

use balancebot_msgs::std_msgs::Header;
use balancebot_msgs::{StateEstimate, VoltageCommand};
use controller::{ControlOutput, Controller};
use plant_sim::State;
use plant_sim::params::PlantConfig;
use plant_sim::simulator::Simulator;
use rosnode::{DdsConfig, NodeSetup, RosArgs, RosNode, ServiceFraming, qos};
use std::collections::HashMap;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// LQR gain in the project's convention, `u = −K·s`.
const GAIN: [f64; 4] = [-31.62278, -35.11943, 111.39915, 7.91770];
const PERIOD_S: f64 = 0.001;
const DURATION_S: f64 = 0.5;
const INITIAL_TILT_RAD: f64 = 0.1;
/// Whole-run limit: generous, because the machine is shared and loaded.
const RUN_LIMIT: Duration = Duration::from_secs(240);

fn gain_voltage(state: &State) -> f64 {
    -(GAIN[0] * state.position_m
        + GAIN[1] * state.velocity_m_s
        + GAIN[2] * state.tilt_rad
        + GAIN[3] * state.tilt_rate_rad_s)
}

struct Gain;

impl Controller for Gain {
    fn name(&self) -> &'static str {
        "test-gain"
    }
    fn update(&mut self, state: &State, _period_s: f64) -> ControlOutput {
        ControlOutput {
            voltage_v: gain_voltage(state),
            saturated: false,
        }
    }
    fn reset(&mut self) {}
}

fn plant_config() -> PlantConfig {
    let mut config = PlantConfig::default();
    config.initial_state.tilt_rad = INITIAL_TILT_RAD;
    config
}

fn in_process_csv() -> String {
    let mut simulator = Simulator::from_config(&plant_config()).unwrap();
    balancebot::runner::run_closed_loop(&mut simulator, &mut Gain, None, PERIOD_S, DURATION_S)
        .to_csv()
}

/// A domain shared by this process's runs, away from the default 0 other tools use.
fn domain_id() -> u16 {
    50 + (std::process::id() % 50) as u16
}

/// Kills the child if the test fails before it exits, so nothing is left running.
struct Reaper(Option<Child>);

impl Drop for Reaper {
    fn drop(&mut self) {
        if let Some(child) = &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn plant_command(namespace: &str, csv: &Path) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_plant_sim"));
    command
        .args(["--ros-args", "-r", &format!("__ns:={namespace}")])
        .args(["-p", "run.time_mode:=lockstep"])
        .args(["-p", &format!("run.control_period_s:={PERIOD_S}")])
        .args(["-p", &format!("run.duration_s:={DURATION_S}")])
        .args(["-p", "run.startup_timeout_s:=120"])
        .args(["-p", &format!("initial_state.tilt_rad:={INITIAL_TILT_RAD}")])
        .args(["-p", &format!("run.trajectory_csv:={}", csv.display())])
        .env("ROS_DOMAIN_ID", domain_id().to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    command
}

/// Runs `plant_sim` in lockstep against a gain controller answering each state stamp once
/// (a repeated stamp gets the cached answer, as the contract asks); returns its output.
fn run_over_dds(namespace: &str, csv: &Path) -> Output {
    let setup = NodeSetup {
        name: "test_gain_controller".to_string(),
        namespace: namespace.to_string(),
        dds: DdsConfig::localhost(domain_id()),
        service_framing: ServiceFraming::Enhanced,
        parameters: params::ParameterSet::new(),
    };
    let mut node = RosNode::new(setup, &RosArgs::default()).expect("controller node");
    let states = node
        .subscription::<StateEstimate>("state", qos::reliable())
        .unwrap();
    let commands = node
        .publisher::<VoltageCommand>("voltage_command", qos::reliable())
        .unwrap();

    let mut reaper = Reaper(Some(plant_command(namespace, csv).spawn().expect("spawn")));
    let started = Instant::now();
    let mut answers: HashMap<(i32, u32), VoltageCommand> = HashMap::new();
    loop {
        let child = reaper.0.as_mut().unwrap();
        if child.try_wait().expect("try_wait").is_some() {
            break;
        }
        assert!(
            started.elapsed() < RUN_LIMIT,
            "plant_sim did not finish within {RUN_LIMIT:?}"
        );
        match rosnode::receive(&states, Duration::from_millis(5)) {
            Ok(Some(message)) => {
                let stamp = message.header.stamp;
                let answer = answers
                    .entry((stamp.sec, stamp.nanosec))
                    .or_insert_with(|| {
                        let state = State {
                            position_m: message.position,
                            velocity_m_s: message.velocity,
                            tilt_rad: message.tilt,
                            tilt_rate_rad_s: message.tilt_rate,
                        };
                        VoltageCommand {
                            header: Header::new(stamp, "base_link"),
                            voltage: gain_voltage(&state),
                            saturated: false,
                        }
                    })
                    .clone();
                commands.publish(answer).expect("publish");
            }
            Ok(None) => {}
            Err(e) => panic!("a state sample did not decode: {e:?}"),
        }
    }
    reaper.0.take().unwrap().wait_with_output().expect("output")
}

fn parse_csv(text: &str) -> Vec<Vec<f64>> {
    text.lines()
        .skip(1)
        .map(|line| line.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn lockstep_over_dds_reproduces_the_in_process_runner_and_itself() {
    let dir = tempfile::tempdir().unwrap();
    let expected = in_process_csv();
    let mut csvs = Vec::new();
    for run in 0..2 {
        let csv = dir.path().join(format!("run{run}.csv"));
        let namespace = format!("/plant_sim_test_{}_{run}", std::process::id());
        let output = run_over_dds(&namespace, &csv);
        let stdout = String::from_utf8_lossy(&output.stdout);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            output.status.success(),
            "plant_sim failed: {:?}\nstdout:\n{stdout}\nstderr:\n{stderr}",
            output.status
        );
        let ready: Vec<&str> = stdout
            .lines()
            .filter(|l| l.starts_with("balancebot-ready"))
            .collect();
        assert_eq!(ready, ["balancebot-ready plant_sim"], "stdout:\n{stdout}");
        assert!(
            stdout
                .lines()
                .any(|l| l.starts_with("plant_sim lockstep: 500 periods")),
            "stdout:\n{stdout}"
        );
        eprintln!("run {run}: {}", stdout.lines().last().unwrap_or(""));
        csvs.push(std::fs::read_to_string(&csv).expect("trajectory CSV written"));
    }
    let rows = parse_csv(&csvs[0]);
    let reference = parse_csv(&expected);
    assert_eq!(rows.len(), 501);
    assert_eq!(reference.len(), 501);
    assert_eq!(
        csvs[0].lines().next(),
        Some("t,x,x_dot,theta,theta_dot,voltage")
    );
    for (k, (row, want)) in rows.iter().zip(&reference).enumerate() {
        for (column, (a, b)) in row.iter().zip(want).enumerate() {
            assert!(
                (a - b).abs() <= 1e-12,
                "row {k} column {column}: {a} over DDS vs {b} in process"
            );
        }
    }
    // The robot was caught: the tilt shrank from its initial 0.1 rad.
    assert!(rows[500][3].abs() < INITIAL_TILT_RAD / 2.0);
    assert_eq!(csvs[0], csvs[1], "two lockstep runs differ");
    assert_eq!(csvs[0], expected, "not bit-identical to balancebot::runner");
}

#[test]
fn bad_parameter_exits_1_naming_the_key() {
    let output = Command::new(env!("CARGO_BIN_EXE_plant_sim"))
        .args(["--ros-args", "-p", "run.command_timeout_s:=-1"])
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("run.command_timeout_s"), "{stderr}");
}

#[test]
fn bad_publish_settings_in_the_environment_exit_1_naming_the_variable() {
    for (variable, value) in [
        ("BALANCEBOT_RELIABLE_PUBLISH", "wiat"),
        ("BALANCEBOT_RELIABLE_SEND_WINDOW", "0"),
    ] {
        // a value taken for the default would start the node: it is killed after 10 s
        let mut child = Command::new(env!("CARGO_BIN_EXE_plant_sim"))
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .env(variable, value)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while child.try_wait().unwrap().is_none() && std::time::Instant::now() < deadline {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let _ = child.kill();
        let output = child.wait_with_output().unwrap();
        assert_eq!(output.status.code(), Some(1), "{variable}={value}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains(variable) && stderr.contains(value),
            "{stderr}"
        );
    }
}

#[test]
fn help_documents_topics_and_parameters() {
    let output = Command::new(env!("CARGO_BIN_EXE_plant_sim"))
        .arg("--help")
        .output()
        .unwrap();
    assert!(output.status.success());
    let help = String::from_utf8_lossy(&output.stdout);
    for word in [
        "voltage_command",
        "joint_states",
        "rosgraph_msgs/msg/Clock",
        "run.time_mode",
        "run.trajectory_csv",
        "lockstep",
    ] {
        assert!(help.contains(word), "--help lacks {word}");
    }
}
