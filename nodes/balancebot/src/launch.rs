//! `balancebot run`: starts the node processes of a scenario (as `ros2 launch` would), waits for
//! them to find each other, runs the scenario, stops them cleanly and reports.
//!
//! The launcher itself speaks no DDS. It resolves the configuration like `balancebot sim` does,
//! hands each node exactly its merged section as a `--params-file` (plus the `run.*` keys that
//! tie them together: time mode, control period, duration, the controller's design model), and
//! reads the plant's stdout: its ready line says the loop is connected (the first command
//! arrived), its exit says the run is over. Every node is local, so discovery stays on
//! loopback (`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`) unless the environment sets a range.
//!
//! Recording: unless told not to, the `recorder` node is started first and waited for (its
//! ready line says it is subscribed), so no message of the run is missed; it is stopped last,
//! after the nodes it records, so it sees their final messages and finishes the bag. It gets
//! the run's provenance (scenario, controller, gains, plant parameters, git revision, the
//! parameter files as attachments) through a provenance file.

use crate::model;
use crate::scenario::{self, Run};
use crate::setup::{self, Setup};
use balancebot_msgs::topics;
use controller::Strategy;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// How the nodes follow time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TimeMode {
    /// Sim time: the plant advances one control period per command (fast, deterministic).
    Lockstep,
    /// Wall-clock time at the control rate.
    Realtime,
}

impl TimeMode {
    fn name(self) -> &'static str {
        match self {
            TimeMode::Lockstep => "lockstep",
            TimeMode::Realtime => "realtime",
        }
    }
}

/// The process on the plant side of the loop: both publish the same topics with the same
/// types and QoS and take the same command, so the controller and disturbance nodes do not
/// know which one runs.
#[derive(Clone, Debug, PartialEq)]
pub enum PlantSide {
    /// `plant_sim`: the simulated plant of the setup.
    Sim,
    /// `hw_bridge`: a robot (or `mcu_emulator`) behind a serial port.
    Hw {
        /// The serial device, e.g. `/dev/ttyACM0` or an emulator's `--link` path.
        port: PathBuf,
        /// Forward the scenario's disturbance to the microcontroller as the HIL-only frame
        /// (only an emulator acts on it; a real robot is pushed by hand).
        forward_disturbance: bool,
    },
}

impl PlantSide {
    /// The node (and binary) name of this side.
    pub fn node_name(&self) -> &'static str {
        match self {
            PlantSide::Sim => setup::PLANT_NODE,
            PlantSide::Hw { .. } => HW_BRIDGE_NODE,
        }
    }
}

/// The hardware bridge's node and binary name.
pub const HW_BRIDGE_NODE: &str = topics::HW_BRIDGE_NODE;

/// What `balancebot run` was asked to do.
#[derive(Clone, Debug)]
pub struct LaunchOptions {
    pub strategy: Strategy,
    pub time: TimeMode,
    /// Which node closes the loop: plant_sim or the hardware bridge.
    pub plant: PlantSide,
    /// Where the run's files go (parameter files, node logs, trajectory).
    pub run_dir: PathBuf,
    /// How long the nodes may take to connect.
    pub discovery_timeout: Duration,
    /// Directory holding the node binaries (default: beside this executable).
    pub bin_dir: PathBuf,
    /// The controller node binary instead of `bin_dir/controller`: one built with extra
    /// controllers (`controller_node::run_with`).
    pub controller_node: Option<PathBuf>,
    /// Record the run into this bag folder (which must not exist or be empty); `None`: no
    /// recording.
    pub bag_dir: Option<PathBuf>,
}

/// The line the plant prints once the loop is connected.
const READY_PREFIX: &str = topics::READY_LINE_PREFIX;

/// The directory of the running executable: node binaries are built beside it.
pub fn default_bin_dir() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."))
}

/// A unique run id: `<scenario>-<controller>-<unix seconds>-<pid>`.
pub fn run_id(setup: &Setup, strategy: Strategy) -> String {
    let seconds = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let scenario = Path::new(&setup.scenario)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run".into());
    format!(
        "{scenario}-{}-{seconds}-{}",
        strategy.name(),
        std::process::id()
    )
}

/// How long the recorder may take to subscribe.
const RECORDER_READY_TIMEOUT: Duration = Duration::from_secs(20);

/// How long the recorder may take to finish its bag after SIGINT.
const RECORDER_STOP_GRACE: Duration = Duration::from_secs(20);

struct NodeProcess {
    name: &'static str,
    child: Child,
    log_path: PathBuf,
}

impl NodeProcess {
    fn stop(&mut self, grace: Duration) -> Option<i32> {
        if let Ok(Some(status)) = self.child.try_wait() {
            return status.code();
        }
        // SIGINT first, as ros2 launch does, so nodes flush and exit 0
        if let Ok(pid) = libc::pid_t::try_from(self.child.id()) {
            // SAFETY: kill(2) on our own child, which has not been waited for (so its pid
            // cannot have been reused).
            unsafe {
                libc::kill(pid, libc::SIGINT);
            }
        }
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                return status.code();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        self.child.wait().ok().and_then(|s| s.code())
    }

    fn log_tail(&self) -> String {
        let text = std::fs::read_to_string(&self.log_path).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(5)..].join("\n    ")
    }
}

fn spawn(
    name: &'static str,
    options: &LaunchOptions,
    params_file: &Path,
    stdout: Stdio,
) -> Result<NodeProcess, String> {
    let binary = match &options.controller_node {
        Some(path) if name == setup::CONTROLLER_NODE => path.clone(),
        _ => options.bin_dir.join(name),
    };
    if !binary.exists() {
        return Err(format!(
            "node binary {} not found (build the nodes: cargo build --release --workspace)",
            binary.display()
        ));
    }
    let log_path = options.run_dir.join(format!("{name}.log"));
    let log =
        std::fs::File::create(&log_path).map_err(|e| format!("{}: {e}", log_path.display()))?;
    let mut command = Command::new(&binary);
    command
        .arg("--ros-args")
        .arg("--params-file")
        .arg(params_file)
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(log);
    if std::env::var_os("ROS_AUTOMATIC_DISCOVERY_RANGE").is_none() {
        command.env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST");
    }
    crate::interrupt::die_with_parent(&mut command);
    let child = command
        .spawn()
        .map_err(|e| format!("starting {}: {e}", binary.display()))?;
    Ok(NodeProcess {
        name,
        child,
        log_path,
    })
}

/// Runs the scenario of `setup` over DDS with the node processes; returns the run measured from
/// the plant's trajectory.
pub fn launch(setup: &Setup, options: &LaunchOptions) -> Result<Run, String> {
    std::fs::create_dir_all(&options.run_dir)
        .map_err(|e| format!("{}: {e}", options.run_dir.display()))?;
    let mut parameters = setup.parameters.clone();
    let mode = options.time.name();
    let trajectory_path = options.run_dir.join("trajectory.csv");
    let (_, onset_s) = scenario::disturbance(setup)?;
    let with_disturbance = setup
        .disturbance
        .as_ref()
        .is_some_and(|d| d.profile != disturbance::ProfileKind::None);
    let linear = model::linear_model(setup)?;
    let a: Vec<String> = (0..4)
        .flat_map(|i| (0..4).map(move |j| (i, j)))
        .map(|(i, j)| format!("{:?}", linear.a[(i, j)]))
        .collect();
    let b: Vec<String> = (0..4).map(|i| format!("{:?}", linear.b[i])).collect();
    // `{:?}` keeps a decimal point on every float ("10.0", not "10"): ROS 2 parameters are
    // typed, and an integer where a double is declared is refused
    let set = |parameters: &mut params::ParameterSet, node: &str, key: &str, value: String| {
        parameters
            .set_override(node, key, &value)
            .map_err(|e| e.to_string())
    };
    let plant_node = options.plant.node_name();
    if let PlantSide::Hw {
        port,
        forward_disturbance,
    } = &options.plant
    {
        if options.time != TimeMode::Realtime {
            return Err("--plant hw runs in real time only (a robot cannot wait for a command): use --time realtime".into());
        }
        set(
            &mut parameters,
            plant_node,
            "port",
            yaml_string(&port.display().to_string()),
        )?;
        // the launcher runs a scenario end to end: arm once calibrated and upright
        set(&mut parameters, plant_node, "arm_on_start", "true".into())?;
        set(
            &mut parameters,
            plant_node,
            "hil.forward_disturbance",
            forward_disturbance.to_string(),
        )?;
    }
    set(&mut parameters, plant_node, "run.time_mode", mode.into())?;
    set(
        &mut parameters,
        plant_node,
        "run.control_period_s",
        format!("{:?}", setup.controller.control_period_s),
    )?;
    set(
        &mut parameters,
        plant_node,
        "run.duration_s",
        format!("{:?}", setup.run.duration_s),
    )?;
    set(
        &mut parameters,
        plant_node,
        "run.wait_for_disturbance",
        with_disturbance.to_string(),
    )?;
    set(
        &mut parameters,
        plant_node,
        "run.trajectory_csv",
        format!("'{}'", trajectory_path.display()),
    )?;
    set(
        &mut parameters,
        setup::CONTROLLER_NODE,
        "strategy",
        options.strategy.name().into(),
    )?;
    set(
        &mut parameters,
        setup::CONTROLLER_NODE,
        "run.time_mode",
        mode.into(),
    )?;
    // only a position-offset disturbance reaches the controller; only then must it wait for
    // each one in lockstep (waiting otherwise adds the clock→disturbance hop to every period)
    let offset_disturbance = with_disturbance
        && setup
            .disturbance
            .as_ref()
            .is_some_and(|d| d.injection == disturbance::Injection::PositionOffset);
    set(
        &mut parameters,
        setup::CONTROLLER_NODE,
        "run.wait_for_disturbance",
        offset_disturbance.to_string(),
    )?;
    // the controller designs on exactly the model the in-process runner uses
    set(
        &mut parameters,
        setup::CONTROLLER_NODE,
        "run.design_model",
        "explicit".into(),
    )?;
    set(
        &mut parameters,
        setup::CONTROLLER_NODE,
        "run.model_a",
        format!("[{}]", a.join(", ")),
    )?;
    set(
        &mut parameters,
        setup::CONTROLLER_NODE,
        "run.model_b",
        format!("[{}]", b.join(", ")),
    )?;
    set(
        &mut parameters,
        setup::DISTURBANCE_NODE,
        "run.time_mode",
        mode.into(),
    )?;
    if options.time == TimeMode::Realtime {
        set(
            &mut parameters,
            setup::DISTURBANCE_NODE,
            "run.duration_s",
            format!("{:?}", setup.run.duration_s + 5.0),
        )?;
    } else {
        // the grid and the end of the plant's periods, for publishing ahead of the ticks
        set(
            &mut parameters,
            setup::DISTURBANCE_NODE,
            "run.control_period_s",
            format!("{:?}", setup.controller.control_period_s),
        )?;
        set(
            &mut parameters,
            setup::DISTURBANCE_NODE,
            "run.duration_s",
            format!("{:?}", setup.run.duration_s),
        )?;
    }

    let mut nodes_to_start: Vec<&'static str> = vec!["controller", plant_node];
    // In realtime the disturbance node's schedule runs from its own start, and the plant side
    // only closes the loop once connected (hw_bridge: calibrated and armed, which takes
    // seconds), so it starts when the plant is ready; in lockstep it follows /clock and must
    // be up before the first tick.
    let deferred_disturbance = with_disturbance && options.time == TimeMode::Realtime;
    if with_disturbance {
        nodes_to_start.insert(0, "disturbance");
    }
    let mut params_files = Vec::new();
    for name in &nodes_to_start {
        let params_file = options.run_dir.join(format!("{name}.params.yaml"));
        std::fs::write(&params_file, parameters.to_params_file(name))
            .map_err(|e| format!("{}: {e}", params_file.display()))?;
        params_files.push(params_file);
    }
    let mut recorder = match &options.bag_dir {
        Some(bag_dir) => Some(start_recorder(
            setup,
            options,
            bag_dir,
            onset_s,
            &params_files,
        )?),
        None => None,
    };
    let mut processes: Vec<NodeProcess> = Vec::new();
    let (lines_tx, lines_rx) = mpsc::channel::<String>();
    let mut deferred: Option<(&'static str, PathBuf)> = None;
    for (name, params_file) in nodes_to_start.iter().zip(&params_files) {
        if deferred_disturbance && *name == "disturbance" {
            deferred = Some((name, params_file.clone()));
            continue;
        }
        let is_plant = *name == plant_node;
        let stdout = if is_plant {
            Stdio::piped()
        } else {
            Stdio::null()
        };
        match spawn(name, options, params_file, stdout) {
            Ok(mut process) => {
                if is_plant && let Some(out) = process.child.stdout.take() {
                    let tx = lines_tx.clone();
                    std::thread::spawn(move || {
                        for line in BufReader::new(out).lines().map_while(Result::ok) {
                            if tx.send(line).is_err() {
                                break;
                            }
                        }
                    });
                }
                processes.push(process);
            }
            Err(e) => {
                for p in &mut processes {
                    p.stop(Duration::from_secs(2));
                }
                if let Some(recorder) = &mut recorder {
                    recorder.process.stop(RECORDER_STOP_GRACE);
                }
                return Err(e);
            }
        }
    }
    drop(lines_tx);
    let result = supervise(setup, options, &mut processes, &lines_rx, deferred);
    let mut exit_codes: Vec<(&str, Option<i32>)> = processes
        .iter_mut()
        .map(|p| (p.name, p.stop(Duration::from_secs(5))))
        .collect();
    // last, so that it has seen every message of the nodes it records
    if let Some(recorder) = &mut recorder {
        exit_codes.push(("recorder", recorder.process.stop(RECORDER_STOP_GRACE)));
    }
    if let Some(recorder) = recorder {
        processes.push(recorder.process);
    }
    result?;
    for (name, code) in &exit_codes {
        if *code != Some(0) {
            let tail = processes
                .iter()
                .find(|p| p.name == *name)
                .map(|p| p.log_tail())
                .unwrap_or_default();
            return Err(format!(
                "{name} exited with {code:?}; its last log lines:\n    {tail}"
            ));
        }
    }
    let text = std::fs::read_to_string(&trajectory_path).map_err(|e| {
        format!(
            "the plant wrote no trajectory ({}): {e}",
            trajectory_path.display()
        )
    })?;
    let trajectory =
        crate::runner::Trajectory::from_csv(&text, &trajectory_path.display().to_string())?;
    let metrics = scenario::measure(&trajectory, onset_s, setup.plant.voltage_limit());
    Ok(Run {
        strategy: Some(options.strategy),
        trajectory,
        disturbance_onset_s: onset_s,
        metrics,
    })
}

/// The recorder, started and subscribed.
struct Recorder {
    process: NodeProcess,
    /// Its stdout lines; held until it has exited, because a closed pipe would make its
    /// final print fail.
    _lines: mpsc::Receiver<String>,
}

/// The short-form entries every bag of a run carries (the `balancebot` metadata record).
pub fn provenance_entries(
    setup: &Setup,
    options: &LaunchOptions,
    disturbance_onset_s: f64,
) -> Vec<(String, String)> {
    let scenario = Path::new(&setup.scenario)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| setup.scenario.clone());
    let mut entries = vec![
        (
            "controller".to_string(),
            options.strategy.name().to_string(),
        ),
        ("scenario".into(), scenario),
        ("scenario_source".into(), setup.scenario.clone()),
        ("preset".into(), setup.preset.clone()),
        ("time_mode".into(), options.time.name().to_string()),
        ("plant_side".into(), options.plant.node_name().to_string()),
        (
            "software_version".into(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        (
            "plant_model".into(),
            crate::setup::model_name(setup.plant.model).to_string(),
        ),
        ("plant_parameters".into(), format!("{:?}", setup.plant)),
        (
            "controller_config".into(),
            format!("{:?}", setup.controller),
        ),
        ("disturbance".into(), format!("{:?}", setup.disturbance)),
        (
            "disturbance_onset_s".into(),
            disturbance_onset_s.to_string(),
        ),
        ("duration_s".into(), setup.run.duration_s.to_string()),
    ];
    if let PlantSide::Hw { port, .. } = &options.plant {
        entries.push(("serial_port".into(), port.display().to_string()));
    }
    if let Some(revision) = git_revision(&options.bin_dir) {
        entries.push(("git_revision".into(), revision));
    }
    entries
}

/// `BALANCEBOT_GIT_REVISION`, else `git rev-parse HEAD` (read-only) of the current directory,
/// else of the binaries' directory (a build inside the checkout).
fn git_revision(bin_dir: &Path) -> Option<String> {
    if let Ok(revision) = std::env::var("BALANCEBOT_GIT_REVISION") {
        return Some(revision);
    }
    [Path::new("."), bin_dir].into_iter().find_map(|dir| {
        let output = Command::new("git")
            .arg("-C")
            .arg(dir)
            .args(["rev-parse", "HEAD"])
            .stderr(Stdio::null())
            .output()
            .ok()?;
        let revision = String::from_utf8(output.stdout).ok()?.trim().to_string();
        (output.status.success() && !revision.is_empty()).then_some(revision)
    })
}

/// A YAML double-quoted scalar (JSON string syntax is valid YAML).
fn yaml_string(text: &str) -> String {
    serde_json::to_string(text).unwrap_or_else(|_| "''".into())
}

/// Writes the recorder's parameter and provenance files, starts it and waits for its ready
/// line.
fn start_recorder(
    setup: &Setup,
    options: &LaunchOptions,
    bag_dir: &Path,
    disturbance_onset_s: f64,
    attachments: &[PathBuf],
) -> Result<Recorder, String> {
    let provenance_path = options.run_dir.join("provenance.yaml");
    let mut text = String::from("entries:\n");
    for (key, value) in provenance_entries(setup, options, disturbance_onset_s) {
        text.push_str(&format!("  {key}: {}\n", yaml_string(&value)));
    }
    text.push_str("attachments:\n");
    let scenario_file = Path::new(&setup.scenario);
    let files = attachments
        .iter()
        .map(PathBuf::as_path)
        .chain(scenario_file.is_file().then_some(scenario_file));
    for file in files {
        text.push_str(&format!(
            "  - {}\n",
            yaml_string(&file.display().to_string())
        ));
    }
    std::fs::write(&provenance_path, text)
        .map_err(|e| format!("{}: {e}", provenance_path.display()))?;
    let params_path = options.run_dir.join("recorder.params.yaml");
    // a topic no node of this run publishes would only be an empty channel in the bag: the
    // bridge's status in a simulation, /clock on hardware (it runs on the wall clock)
    let absent_topic = match options.plant {
        PlantSide::Sim => topics::BRIDGE_STATUS,
        PlantSide::Hw { .. } => topics::CLOCK,
    };
    let params = format!(
        "recorder:\n  ros__parameters:\n    exclude_topics: [{absent_topic}]\n    run:\n      bag_path: {}\n      use_sim_time: {}\n      provenance_file: {}\n",
        yaml_string(&bag_dir.display().to_string()),
        options.time == TimeMode::Lockstep,
        yaml_string(&provenance_path.display().to_string()),
    );
    std::fs::write(&params_path, params).map_err(|e| format!("{}: {e}", params_path.display()))?;
    let mut process = spawn("recorder", options, &params_path, Stdio::piped())?;
    let Some(stdout) = process.child.stdout.take() else {
        process.stop(RECORDER_STOP_GRACE);
        return Err("the recorder's stdout is not readable".into());
    };
    let (tx, rx) = mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let started = Instant::now();
    loop {
        if let Err(interrupted) = crate::interrupt::check() {
            process.stop(RECORDER_STOP_GRACE);
            return Err(format!("{interrupted} before the recorder was ready"));
        }
        match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(line) if line.starts_with(READY_PREFIX) => break,
            Ok(line) => eprintln!("[recorder] {line}"),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                let tail = process.log_tail();
                process.stop(Duration::from_secs(1));
                return Err(format!(
                    "the recorder stopped before it was ready; its last log lines:\n    {tail}"
                ));
            }
        }
        if started.elapsed() > RECORDER_READY_TIMEOUT {
            process.stop(RECORDER_STOP_GRACE);
            return Err(format!(
                "the recorder was not ready within {} s",
                RECORDER_READY_TIMEOUT.as_secs()
            ));
        }
    }
    eprintln!(
        "balancebot run: recorder ready after {:.2} s, recording into {}",
        started.elapsed().as_secs_f64(),
        bag_dir.display()
    );
    Ok(Recorder {
        process,
        _lines: rx,
    })
}

/// Watches the nodes until the plant side exits after its run; `start_when_ready` is started
/// once the plant's ready line arrives.
fn supervise(
    setup: &Setup,
    options: &LaunchOptions,
    processes: &mut Vec<NodeProcess>,
    lines: &mpsc::Receiver<String>,
    mut start_when_ready: Option<(&'static str, PathBuf)>,
) -> Result<(), String> {
    let started = Instant::now();
    let mut ready = false;
    // lockstep runs far faster than real time; allow real time plus a margin either way
    let run_limit = Duration::from_secs_f64(setup.run.duration_s * 3.0 + 60.0);
    loop {
        // before the exits: a Ctrl-C in the terminal stops the nodes by itself as well
        if let Err(interrupted) = crate::interrupt::check() {
            return Err(format!(
                "{interrupted}: the nodes were asked to stop (the recorder last, so the bag is complete)"
            ));
        }
        for p in processes.iter_mut() {
            if let Ok(Some(status)) = p.child.try_wait() {
                if p.name == options.plant.node_name() && status.success() && ready {
                    return Ok(());
                }
                return Err(format!(
                    "{} stopped early ({status}); its last log lines:\n    {}",
                    p.name,
                    p.log_tail()
                ));
            }
        }
        match lines.recv_timeout(Duration::from_millis(50)) {
            Ok(line) if line.starts_with(READY_PREFIX) => {
                ready = true;
                eprintln!(
                    "balancebot run: nodes connected after {:.2} s",
                    started.elapsed().as_secs_f64()
                );
                if let Some((name, params_file)) = start_when_ready.take() {
                    processes.push(spawn(name, options, &params_file, Stdio::null())?);
                }
            }
            Ok(line) => eprintln!("[{}] {line}", options.plant.node_name()),
            Err(mpsc::RecvTimeoutError::Timeout) | Err(mpsc::RecvTimeoutError::Disconnected) => {}
        }
        if !ready && started.elapsed() > options.discovery_timeout {
            let names: Vec<&str> = processes.iter().map(|p| p.name).collect();
            return Err(format!(
                "the nodes ({}) found no peers within {:.0} s: {} never received a command. \
                 Check that they share ROS_DOMAIN_ID and a discovery range (ROS_AUTOMATIC_DISCOVERY_RANGE={}){}; logs in {}",
                names.join(", "),
                options.discovery_timeout.as_secs_f64(),
                options.plant.node_name(),
                std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
                    .unwrap_or_else(|_| "LOCALHOST (set by the launcher)".into()),
                match &options.plant {
                    PlantSide::Sim => String::new(),
                    PlantSide::Hw { port, .. } => format!(
                        ", and that {} answers (the bridge is ready once the link is up, the gyro is calibrated and the motors are armed)",
                        port.display()
                    ),
                },
                options.run_dir.display()
            ));
        }
        if started.elapsed() > run_limit {
            return Err(format!(
                "the run did not finish within {:.0} s",
                run_limit.as_secs_f64()
            ));
        }
    }
}
