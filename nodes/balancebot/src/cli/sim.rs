//! `balancebot sim`: a scenario in-process (lockstep, deterministic), one controller, all of
//! them, or open loop on an input table.

use super::{ConfigArgs, Error, strategy, strategy_parser};
use crate::{bag_record, report, runner, scenario, setup};
use controller::Strategy;
use std::path::PathBuf;

/// The scenario of `sim --controller open-loop` unless one is named: upright start, no
/// disturbance, so the plant gets the input table and nothing else.
const OPEN_LOOP_SCENARIO: &str = "quiet";

#[derive(clap::Args)]
pub struct Args {
    /// Control law (any registered one), `all` for every registered controller side by side,
    /// or `open-loop` to apply the voltages of --input-csv (system identification: with no
    /// --scenario the plant starts upright and gets that input and nothing else; name a
    /// scenario to add its initial state and disturbance).
    #[arg(long, default_value = "lqr", value_parser = strategy_parser(&["all", "open-loop"]))]
    controller: String,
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
    /// Replay one run of a `montecarlo` or `sweep` results file exactly, as the batch ran it
    /// (its robot, sensor, delay and push; the controller designed on the nominal plant); the
    /// job's configuration comes from the file, so give no other configuration.
    #[arg(long, value_name = "RESULTS.jsonl:INDEX", conflicts_with_all = ["input_csv", "bag"])]
    run_of: Option<String>,
}

pub fn run(args: Args) -> Result<(), Error> {
    if let Some(text) = &args.run_of {
        return run_of(&args, text);
    }
    let open_loop = args.controller == "open-loop";
    let mut choices = args.config.choices();
    // System identification applies the input table and nothing else: the default scenario's
    // push would be added on top of it unseen.
    if open_loop && choices.scenario.is_none() {
        choices.scenario = Some(OPEN_LOOP_SCENARIO.to_string());
    }
    let setup = setup::load(&choices).map_err(|e| e.to_string())?;
    let strategies: Vec<Option<Strategy>> = match args.controller.as_str() {
        "open-loop" => vec![None],
        "all" => setup
            .controller
            .strategies()
            .into_iter()
            .map(Some)
            .collect(),
        name => vec![Some(strategy(name)?)],
    };
    if open_loop && args.input_csv.is_none() {
        return Err("--controller open-loop needs --input-csv FILE (columns t,voltage)".into());
    }
    if !open_loop && args.input_csv.is_some() {
        return Err("--input-csv is only used with --controller open-loop".into());
    }
    let inputs = match &args.input_csv {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
            Some(runner::parse_input_csv(&text, &path.display().to_string())?)
        }
        None => None,
    };
    let mut runs = Vec::new();
    for strategy in &strategies {
        let run = scenario::execute(&setup, *strategy, inputs.as_deref())?;
        if let Some(path) = &args.output_csv {
            let path = if strategies.len() > 1 {
                report::suffixed(path, run.label())
            } else {
                path.clone()
            };
            std::fs::write(&path, run.trajectory.to_csv())
                .map_err(|e| format!("{}: {e}", path.display()))?;
        }
        if let Some(directory) = &args.bag {
            let directory = if strategies.len() > 1 {
                let mut name = directory.as_os_str().to_os_string();
                name.push(format!("-{}", run.label()));
                PathBuf::from(name)
            } else {
                directory.clone()
            };
            bag_record::record_run(&directory, &setup, &run, &setup.scenario)?;
        }
        runs.push(run);
    }
    print!("{}", report::render(&setup, &runs, args.format)?);
    if args.format != report::Format::Markdown {
        for note in report::not_measured(&runs) {
            eprintln!("balancebot sim: {note}");
        }
    }
    Ok(())
}

/// `sim --run-of RESULTS.jsonl:INDEX`.
fn run_of(args: &Args, text: &str) -> Result<(), Error> {
    let c = &args.config;
    if c.plant.is_some()
        || c.preset.is_some()
        || c.scenario.is_some()
        || !c.params_files.is_empty()
        || !c.params.is_empty()
    {
        return Err(format!(
            "--run-of {text}: the run's configuration comes from the results file; give no --plant, --preset, --scenario, --params-file or --param"
        ));
    }
    let (file, index) = crate::robustness::parse_run_of(text)?;
    let (setup, run, record) = crate::robustness::replay_as_sim(&file, index)?;
    if let Some(path) = &args.output_csv {
        std::fs::write(path, run.trajectory.to_csv())
            .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let values: Vec<String> = record
        .values
        .iter()
        .map(|(k, v)| format!("{k}:={v}"))
        .collect();
    eprintln!(
        "balancebot sim: run {index} of {} ({}): {}{}; values {}",
        file.display(),
        record.controller,
        if record.survived {
            "survived"
        } else {
            "failed"
        },
        record
            .fell_at_s
            .map(|t| format!(", fell at {t} s (the run ends there)"))
            .unwrap_or_default(),
        values.join(" ")
    );
    print!("{}", report::render(&setup, &[run], args.format)?);
    Ok(())
}
