//! `balancebot`: model analysis, in-process simulation runs and response metrics for the
//! two-wheeled self-balancing robot of the paper.

use balancebot::report;
use balancebot::setup::{self, Choices};
use clap::{Args, Parser, Subcommand, ValueEnum};
use plant_sim::params::PlantModel;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "balancebot",
    version,
    about = "Two-wheeled self-balancing robot: plant models, PD/LQR/SMC/FLC controllers, scenarios and metrics",
    long_about = "Two-wheeled self-balancing robot: plant models, PD/LQR/SMC/FLC controllers, scenarios and metrics.\n\n\
Configuration comes from ROS 2 parameter files: the built-in Table 1 robot, a preset (controller gains \
and plant options), a scenario (initial state, disturbance, duration), then any --params-file and \
--param NODE.KEY:=VALUE overrides, later ones winning key by key. Units are SI; the sign convention \
is x forward, tilt positive leaning forward, positive voltage driving forward."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Linearize the plant at upright and print A, B, eigenvalues, controllability, the θ/V
    /// transfer function, the LQR gain for the configured Q, R and the closed-loop eigenvalues,
    /// beside the paper's eq. 5/6.
    Model {
        #[command(flatten)]
        config: ConfigArgs,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Run a scenario in-process (lockstep, deterministic) and print the metric table.
    Sim {
        /// Control law, `all` for the four-controller comparison, or `open-loop` to apply the
        /// voltages of --input-csv (system identification: with no --scenario the plant starts
        /// upright and gets that input and nothing else; name a scenario to add its initial
        /// state and disturbance).
        #[arg(long, value_enum, default_value = "lqr")]
        controller: ControllerChoice,
        #[command(flatten)]
        config: ConfigArgs,
        /// Open-loop input: CSV with columns `t,voltage` (s, V); the voltage of a row is held
        /// until the next row.
        #[arg(long, value_name = "FILE")]
        input_csv: Option<PathBuf>,
        /// Write the trajectory as CSV with columns `t,x,x_dot,theta,theta_dot,voltage` (SI).
        /// With `--controller all`, one file per controller: FILE with `-pd`, `-lqr`, … before
        /// the extension.
        #[arg(long, value_name = "FILE")]
        output_csv: Option<PathBuf>,
        /// Output format of the metric table.
        #[arg(long, value_enum, default_value = "markdown")]
        format: report::Format,
        /// Also record the run as a rosbag2 bag folder DIR (/state, /voltage_command,
        /// /disturbance, sim-time log times). With `--controller all`, one bag per controller:
        /// DIR with `-pd`, `-lqr`, … appended.
        #[arg(long, value_name = "DIR")]
        bag: Option<PathBuf>,
    },
    /// Run a scenario over DDS with the node processes (plant_sim, controller, disturbance), as
    /// `ros2 launch` would: start them, wait until they find each other, run, stop them, and
    /// print the metric table. Discovery stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)
    /// unless the environment sets a range.
    Run {
        /// Control law.
        #[arg(long, value_enum, default_value = "lqr")]
        controller: StrategyChoice,
        /// The plant side: `sim` (plant_sim node) or `hw` (the hw_bridge node on a serial port:
        /// a robot, or `mcu_emulator` for hardware-in-the-loop; real time only).
        #[arg(long, value_enum, default_value = "sim")]
        plant: PlantSide,
        /// Serial device of the robot's microcontroller (with --plant hw), e.g. /dev/ttyACM0 or
        /// the --link path of an mcu_emulator.
        #[arg(long, value_name = "DEVICE", required_if_eq("plant", "hw"))]
        port: Option<PathBuf>,
        /// With --plant hw: send the scenario's disturbance to the microcontroller as the
        /// HIL-only frame, so an mcu_emulator applies the push (a real robot ignores it).
        #[arg(long, requires = "port")]
        hil_disturbance: bool,
        /// Plant model of plant_sim; also picks the preset meant for it unless --preset is given.
        #[arg(long, value_enum)]
        model: Option<PlantChoice>,
        /// Time mode: `lockstep` (sim time, one control period per command, deterministic) or
        /// `realtime` (wall clock at the control rate). Default: lockstep with --plant sim,
        /// realtime with --plant hw (the only mode hardware has).
        #[arg(long, value_enum)]
        time: Option<balancebot::launch::TimeMode>,
        /// Preset: `paper`, `nonlinear-12v`, or a file.
        #[arg(long, value_name = "NAME|FILE")]
        preset: Option<String>,
        /// Scenario: `paper-impulse` (default), `initial-tilt`, `quiet`, or a file.
        #[arg(long, value_name = "NAME|FILE")]
        scenario: Option<String>,
        /// Extra ROS 2 parameter file(s), applied after the preset and scenario (a `hw_bridge:`
        /// section configures the bridge with --plant hw).
        #[arg(long = "params-file", value_name = "FILE")]
        params_files: Vec<PathBuf>,
        /// Override one parameter, e.g. `controller.pd.kp:=3.0` or `hw_bridge.estimator:=kalman`.
        #[arg(long = "param", short = 'p', value_name = "NODE.KEY:=VALUE")]
        params: Vec<String>,
        /// Folder for the run's parameter files, node logs and trajectory (default bags/<run-id>.run,
        /// beside the bag folder bags/<run-id>).
        #[arg(long, value_name = "DIR")]
        run_dir: Option<PathBuf>,
        /// How long the nodes may take to connect, s.
        #[arg(long, default_value_t = 20.0)]
        discovery_timeout_s: f64,
        /// Copy the plant's trajectory CSV (t,x,x_dot,theta,theta_dot,voltage) here.
        #[arg(long, value_name = "FILE")]
        output_csv: Option<PathBuf>,
        /// Output format of the metric table.
        #[arg(long, value_enum, default_value = "markdown")]
        format: report::Format,
        /// Record the run into this bag folder (default: bags/<run-id>, or DIR/bag with
        /// --run-dir DIR).
        #[arg(long, value_name = "DIR")]
        bag: Option<PathBuf>,
        /// Do not start the recorder (no bag).
        #[arg(long)]
        no_record: bool,
    },
    /// Publish a bag's messages onto DDS with their recorded timing, as `ros2 bag play` does
    /// (QoS per topic from the bag's offered_qos_profiles; only balancebot's message types).
    Replay {
        /// Bag folder or .mcap file.
        #[arg(value_name = "BAG")]
        bag: PathBuf,
        /// Playback speed factor.
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        /// Skip this much of the bag's start, s.
        #[arg(long, default_value_t = 0.0)]
        start_offset: f64,
        /// Play again from the start after the end, until interrupted.
        #[arg(long = "loop")]
        repeat: bool,
        /// Only these topics.
        #[arg(long, num_args = 1..)]
        topics: Vec<String>,
        /// Publish /clock from the messages' log times.
        #[arg(long)]
        clock: bool,
        /// Before playing, wait up to this long for every topic to have a subscriber, s.
        #[arg(long, default_value_t = 0.0)]
        wait_for_subscribers_s: f64,
        /// Lockstep, as plant_sim drives a controller: ignore the recorded timing and send each
        /// /state once /voltage_command has answered the previous one (reproducible under load).
        #[arg(long)]
        lockstep: bool,
    },
    /// The paper's four-controller comparison as a report folder: runs PD, LQR, SMC and FLC
    /// (over DDS with the node processes, lockstep, or --in-process: the same numbers), prints
    /// Tables 4-5 beside the paper's values and writes report.md, table4_x.csv,
    /// table5_theta.csv and the plots (θ(t), x(t) as in Fig. 12, and V(t); SVG and PNG).
    /// Over DDS it needs the node binaries beside this one: `cargo build --release --workspace`.
    Compare {
        #[command(flatten)]
        config: ConfigArgs,
        /// Run in this process instead of over DDS (no node binaries needed).
        #[arg(long)]
        in_process: bool,
        /// Report folder (default bags/compare-<scenario>-<plant>-<UTC timestamp>).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Output format of the tables printed on stdout (report.md is always markdown).
        #[arg(long, value_enum, default_value = "markdown")]
        format: report::Format,
        /// How long the nodes of one run may take to connect, s.
        #[arg(long, default_value_t = 20.0)]
        discovery_timeout_s: f64,
        /// No progress bar (it is off anyway when stderr is not a terminal).
        #[arg(long)]
        quiet: bool,
    },
    /// Response metrics of θ(t), x(t) and V(t) recorded in rosbag2 bags (folders or .mcap files,
    /// written by balancebot or by `ros2 bag record`).
    Analyze {
        /// Bag folders or .mcap files.
        #[arg(required = true, value_name = "BAG")]
        bags: Vec<PathBuf>,
        /// Tilt signal as TOPIC:FIELD; `pitch` takes the pitch of an Imu's orientation
        /// (e.g. `/imu:pitch`). Default `/state:tilt`; a bag without /state but with exactly
        /// one sensor_msgs/msg/Imu topic (a robot's `ros2 bag record`) gets that IMU's pitch.
        #[arg(long, value_name = "TOPIC:FIELD")]
        theta: Option<String>,
        /// Position signal as TOPIC:FIELD.
        #[arg(long, default_value = "/state:position", value_name = "TOPIC:FIELD")]
        x: String,
        /// Voltage signal as TOPIC:FIELD.
        #[arg(
            long,
            default_value = "/voltage_command:voltage",
            value_name = "TOPIC:FIELD"
        )]
        voltage: String,
        /// Sample times: the message header stamp, or the bag's log time.
        #[arg(long, value_enum, default_value = "header")]
        time: balancebot::analyze::TimeSource,
        /// Disturbance onset, s after the first sample (default: the bag's provenance, else 0).
        #[arg(long, allow_negative_numbers = true)]
        t0: Option<f64>,
        /// Voltage limit for the saturation metrics, V.
        #[arg(long)]
        voltage_limit: Option<f64>,
        /// Output format of the metric table.
        #[arg(long, value_enum, default_value = "markdown")]
        format: report::Format,
    },
    /// Inspect or repair bags.
    Bag {
        #[command(subcommand)]
        command: BagCommand,
    },
    /// Compute response metrics of one column of a CSV file (e.g. a trajectory from `sim`).
    Metrics {
        /// CSV file with a header; must have a column `t` (s).
        #[arg(long, value_name = "FILE")]
        input_csv: PathBuf,
        /// Column to analyse.
        #[arg(long, default_value = "theta")]
        signal: String,
        /// Step-response metrics (python-control `step_info` definitions) instead of
        /// disturbance-response metrics.
        #[arg(long)]
        step: bool,
        /// Final value for --step (default: the last sample).
        #[arg(long, allow_negative_numbers = true)]
        yfinal: Option<f64>,
        /// Disturbance onset, s (disturbance metrics are measured from here).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        t0: f64,
        /// Reference the signal should return to.
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        reference: f64,
    },
    /// Export the fuzzy controller's rule surface (paper Fig. 13) as CSV and/or SVG.
    FlcSurface {
        #[command(flatten)]
        config: ConfigArgs,
        /// Grid points per input axis.
        #[arg(long, default_value_t = 41)]
        grid: usize,
        /// CSV output with columns `error,d_error,output_v` (normalised inputs).
        #[arg(long, value_name = "FILE")]
        csv: Option<PathBuf>,
        /// SVG heat-map output.
        #[arg(long, value_name = "FILE")]
        svg: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum BagCommand {
    /// List a bag's files, topics, types and message counts.
    Info {
        #[arg(value_name = "BAG")]
        bag: PathBuf,
    },
    /// Rewrite every message of every complete chunk of a killed recording into a new, valid
    /// bag (the input is left as it is).
    Recover {
        #[arg(value_name = "BAG")]
        bag: PathBuf,
        /// Output bag folder (default: `<BAG>-recovered` beside the input).
        #[arg(long, value_name = "DIR")]
        output: Option<PathBuf>,
    },
}

/// The scenario of `sim --controller open-loop` unless one is named: upright start, no
/// disturbance, so the plant gets the input table and nothing else.
const OPEN_LOOP_SCENARIO: &str = "quiet";

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum ControllerChoice {
    Pd,
    Lqr,
    Smc,
    Flc,
    All,
    OpenLoop,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum StrategyChoice {
    Pd,
    Lqr,
    Smc,
    Flc,
}

impl StrategyChoice {
    fn strategy(self) -> controller::config::Strategy {
        use controller::config::Strategy;
        match self {
            StrategyChoice::Pd => Strategy::Pd,
            StrategyChoice::Lqr => Strategy::Lqr,
            StrategyChoice::Smc => Strategy::Smc,
            StrategyChoice::Flc => Strategy::Flc,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum PlantSide {
    /// The plant_sim node.
    Sim,
    /// The hardware bridge (IMU + motor driver over a serial port).
    Hw,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum PlantChoice {
    /// Eq. 1–2 (consistent form) with Table 1 parameters.
    Nonlinear,
    /// The paper's eq. 5 as published.
    PaperLinear,
}

#[derive(Args, Clone, Debug, Default)]
struct ConfigArgs {
    /// Plant model; also picks the preset meant for it (paper-linear → `paper`,
    /// nonlinear → `nonlinear-12v`) unless --preset is given.
    #[arg(long, value_enum)]
    plant: Option<PlantChoice>,
    /// Preset: `paper` (Table 3 on eq. 5), `nonlinear-12v` (tuned, 12 V limit), or a file.
    #[arg(long, value_name = "NAME|FILE")]
    preset: Option<String>,
    /// Scenario: `paper-impulse` (default), `initial-tilt`, `quiet`, or a file.
    #[arg(long, value_name = "NAME|FILE")]
    scenario: Option<String>,
    /// Extra ROS 2 parameter file(s), applied after the preset and scenario.
    #[arg(long = "params-file", value_name = "FILE")]
    params_files: Vec<PathBuf>,
    /// Override one parameter, e.g. `controller.pd.kp:=3.0` or `balancebot.duration_s:=5`.
    #[arg(long = "param", short = 'p', value_name = "NODE.KEY:=VALUE")]
    params: Vec<String>,
}

impl ConfigArgs {
    fn choices(&self) -> Choices {
        Choices {
            plant: self.plant.map(plant_model),
            preset: self.preset.clone(),
            scenario: self.scenario.clone(),
            params_files: self.params_files.clone(),
            overrides: self.params.clone(),
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("balancebot: {message}");
            // as a shell reports a process ended by a signal: 128 + its number
            match balancebot::interrupt::received() {
                Some(signal) => ExitCode::from(128u8.saturating_add(signal as u8)),
                None => ExitCode::FAILURE,
            }
        }
    }
}

fn plant_model(choice: PlantChoice) -> PlantModel {
    match choice {
        PlantChoice::Nonlinear => PlantModel::Nonlinear,
        PlantChoice::PaperLinear => PlantModel::PaperLinear,
    }
}

fn run(command: Command) -> Result<(), String> {
    match command {
        Command::Run {
            controller,
            plant,
            port,
            hil_disturbance,
            model,
            time,
            preset,
            scenario,
            params_files,
            params,
            run_dir,
            discovery_timeout_s,
            output_csv,
            format,
            bag,
            no_record,
        } => {
            balancebot::interrupt::install().map_err(|e| format!("signal handlers: {e}"))?;
            let plant = match (plant, port) {
                (PlantSide::Sim, None) => balancebot::launch::PlantSide::Sim,
                (PlantSide::Sim, Some(_)) => {
                    return Err("--port is for --plant hw (plant_sim has no serial port)".into());
                }
                (PlantSide::Hw, Some(port)) => balancebot::launch::PlantSide::Hw {
                    port,
                    forward_disturbance: hil_disturbance,
                },
                (PlantSide::Hw, None) => return Err("--plant hw needs --port DEVICE".into()),
            };
            let time = time.unwrap_or(match plant {
                balancebot::launch::PlantSide::Sim => balancebot::launch::TimeMode::Lockstep,
                balancebot::launch::PlantSide::Hw { .. } => balancebot::launch::TimeMode::Realtime,
            });
            let choices = Choices {
                plant: model.map(plant_model),
                preset,
                scenario,
                params_files,
                overrides: params,
            };
            let setup = setup::load(&choices).map_err(|e| e.to_string())?;
            let strategy = controller.strategy();
            let run_id = balancebot::launch::run_id(&setup, strategy);
            // the bag folder holds only what rosbag2 writes; the run's other files go beside it
            let bag = match (&bag, &run_dir) {
                _ if no_record => None,
                (Some(bag), _) => Some(bag.clone()),
                (None, Some(dir)) => Some(dir.join("bag")),
                (None, None) => Some(PathBuf::from("bags").join(&run_id)),
            };
            let run_dir =
                run_dir.unwrap_or_else(|| PathBuf::from("bags").join(format!("{run_id}.run")));
            let options = balancebot::launch::LaunchOptions {
                strategy,
                time,
                plant,
                run_dir: run_dir.clone(),
                discovery_timeout: std::time::Duration::from_secs_f64(discovery_timeout_s.max(0.1)),
                bin_dir: balancebot::launch::default_bin_dir(),
                bag_dir: bag.clone(),
            };
            let run = balancebot::launch::launch(&setup, &options)?;
            if let Some(path) = output_csv {
                std::fs::write(&path, run.trajectory.to_csv())
                    .map_err(|e| format!("{}: {e}", path.display()))?;
            }
            print!(
                "{}",
                report::render(&setup, std::slice::from_ref(&run), format)?
            );
            eprintln!("balancebot run: files in {}", run_dir.display());
            if let Some(bag) = bag {
                eprintln!("balancebot run: bag {}", bag.display());
            }
            Ok(())
        }
        Command::Replay {
            bag,
            rate,
            start_offset,
            repeat,
            topics,
            clock,
            wait_for_subscribers_s,
            lockstep,
        } => balancebot::replay::replay(&balancebot::replay::ReplayOptions {
            bag,
            rate,
            start_offset_s: start_offset,
            repeat,
            topics,
            clock,
            wait_for_subscribers_s,
            lockstep,
            bin_dir: balancebot::launch::default_bin_dir(),
        }),
        Command::Compare {
            config,
            in_process,
            out,
            format,
            discovery_timeout_s,
            quiet,
        } => {
            use balancebot::compare::{self, CompareOptions, Transport};
            if !in_process {
                balancebot::interrupt::install().map_err(|e| format!("signal handlers: {e}"))?;
            }
            let setup = setup::load(&config.choices()).map_err(|e| e.to_string())?;
            let transport = if in_process {
                Transport::InProcess
            } else {
                Transport::Dds {
                    bin_dir: balancebot::launch::default_bin_dir(),
                    discovery_timeout: std::time::Duration::from_secs_f64(
                        discovery_timeout_s.max(0.1),
                    ),
                }
            };
            let options = CompareOptions {
                transport,
                out_dir: out.unwrap_or_else(|| compare::default_out_dir(&setup)),
                progress: !quiet,
                command_line: std::env::args()
                    .skip(1)
                    .fold("balancebot".to_string(), |line, a| line + " " + &a),
            };
            let comparison = compare::compare(&setup, &options)?;
            print!("{}", report::render(&setup, &comparison.runs, format)?);
            eprintln!(
                "balancebot compare: report in {}",
                comparison.out_dir.join("report.md").display()
            );
            Ok(())
        }
        Command::Model { config, json } => {
            let setup = setup::load(&config.choices()).map_err(|e| e.to_string())?;
            let analysis = balancebot::model::analyse(&setup)?;
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&analysis).map_err(|e| e.to_string())?
                );
            } else {
                print!("{}", analysis.to_text());
            }
            Ok(())
        }
        Command::Sim {
            controller,
            config,
            input_csv,
            output_csv,
            format,
            bag,
        } => {
            let mut choices = config.choices();
            // System identification applies the input table and nothing else: the default
            // scenario's push would be added on top of it unseen.
            if controller == ControllerChoice::OpenLoop && choices.scenario.is_none() {
                choices.scenario = Some(OPEN_LOOP_SCENARIO.to_string());
            }
            let setup = setup::load(&choices).map_err(|e| e.to_string())?;
            let strategies: Vec<Option<controller::config::Strategy>> = match controller {
                ControllerChoice::Pd => vec![Some(controller::config::Strategy::Pd)],
                ControllerChoice::Lqr => vec![Some(controller::config::Strategy::Lqr)],
                ControllerChoice::Smc => vec![Some(controller::config::Strategy::Smc)],
                ControllerChoice::Flc => vec![Some(controller::config::Strategy::Flc)],
                ControllerChoice::All => controller::config::Strategy::ALL
                    .into_iter()
                    .map(Some)
                    .collect(),
                ControllerChoice::OpenLoop => vec![None],
            };
            if controller == ControllerChoice::OpenLoop && input_csv.is_none() {
                return Err(
                    "--controller open-loop needs --input-csv FILE (columns t,voltage)".into(),
                );
            }
            if controller != ControllerChoice::OpenLoop && input_csv.is_some() {
                return Err("--input-csv is only used with --controller open-loop".into());
            }
            let inputs = match &input_csv {
                Some(path) => {
                    let text = std::fs::read_to_string(path)
                        .map_err(|e| format!("{}: {e}", path.display()))?;
                    Some(balancebot::runner::parse_input_csv(
                        &text,
                        &path.display().to_string(),
                    )?)
                }
                None => None,
            };
            let mut runs = Vec::new();
            for strategy in &strategies {
                let run = balancebot::scenario::execute(&setup, *strategy, inputs.as_deref())?;
                if let Some(path) = &output_csv {
                    let path = if strategies.len() > 1 {
                        report::suffixed(path, run.label())
                    } else {
                        path.clone()
                    };
                    std::fs::write(&path, run.trajectory.to_csv())
                        .map_err(|e| format!("{}: {e}", path.display()))?;
                }
                if let Some(directory) = &bag {
                    let directory = if strategies.len() > 1 {
                        let mut name = directory.as_os_str().to_os_string();
                        name.push(format!("-{}", run.label()));
                        PathBuf::from(name)
                    } else {
                        directory.clone()
                    };
                    balancebot::bag_record::record_run(&directory, &setup, &run, &setup.scenario)?;
                }
                runs.push(run);
            }
            print!("{}", report::render(&setup, &runs, format)?);
            if format != report::Format::Markdown {
                for note in report::not_measured(&runs) {
                    eprintln!("balancebot sim: {note}");
                }
            }
            Ok(())
        }
        Command::Analyze {
            bags,
            theta,
            x,
            voltage,
            time,
            t0,
            voltage_limit,
            format,
        } => {
            use balancebot::analyze::{self, SignalKind, SignalSpec};
            let options = analyze::AnalyzeOptions {
                imu_fallback: theta.is_none(),
                signals: vec![
                    SignalSpec::parse(
                        "theta",
                        "rad",
                        SignalKind::Response,
                        theta.as_deref().unwrap_or("/state:tilt"),
                    )?,
                    SignalSpec::parse("x", "m", SignalKind::Response, &x)?,
                    SignalSpec::parse("voltage", "V", SignalKind::Voltage, &voltage)?,
                ],
                time,
                t0_s: t0,
                voltage_limit_v: voltage_limit,
            };
            let mut results = Vec::new();
            for path in &bags {
                results.extend(analyze::analyze_bag(path, &options)?);
            }
            print!("{}", analyze::render(&results, format)?);
            Ok(())
        }
        Command::Bag { command } => match command {
            BagCommand::Info { bag } => {
                print!("{}", balancebot::analyze::info(&bag)?);
                Ok(())
            }
            BagCommand::Recover { bag, output } => {
                print!("{}", balancebot::analyze::recover(&bag, output.as_deref())?);
                Ok(())
            }
        },
        Command::Metrics {
            input_csv,
            signal,
            step,
            yfinal,
            t0,
            reference,
        } => {
            let text = std::fs::read_to_string(&input_csv)
                .map_err(|e| format!("{}: {e}", input_csv.display()))?;
            let json = report::csv_metrics(
                &text,
                &input_csv.display().to_string(),
                &signal,
                step,
                yfinal,
                t0,
                reference,
            )?;
            println!("{json}");
            Ok(())
        }
        Command::FlcSurface {
            config,
            grid,
            csv,
            svg,
        } => {
            if csv.is_none() && svg.is_none() {
                return Err("give --csv FILE and/or --svg FILE".into());
            }
            let setup = setup::load(&config.choices()).map_err(|e| e.to_string())?;
            let flc =
                controller::flc::Flc::new(&setup.controller.flc, setup.controller.voltage_limit_v)
                    .map_err(|e| format!("controller.flc: {e}"))?;
            let surface = flc.rule_surface(grid);
            if let Some(path) = csv {
                std::fs::write(&path, surface.to_csv())
                    .map_err(|e| format!("{}: {e}", path.display()))?;
            }
            if let Some(path) = svg {
                std::fs::write(&path, surface.to_svg())
                    .map_err(|e| format!("{}: {e}", path.display()))?;
            }
            Ok(())
        }
    }
}
