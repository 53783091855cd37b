//! `balancebot sim`: a scenario in-process (lockstep, deterministic), one controller, all of
//! them, or open loop on an input table.

use super::{ConfigArgs, Error, strategy, strategy_parser};
use crate::{bag_record, report, runner, scenario, setup};
use controller::Strategy;
use std::io::Write;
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
        let label = strategy.map(Strategy::name).unwrap_or("open-loop");
        runs.push(run_streamed(
            &args,
            &setup,
            *strategy,
            label,
            strategies.len() > 1,
            inputs.as_deref(),
        )?);
    }
    print!("{}", report::render(&setup, &runs, args.format)?);
    if args.format != report::Format::Markdown {
        for note in report::not_measured(&runs) {
            eprintln!("balancebot sim: {note}");
        }
    }
    Ok(())
}

/// One run, its samples written to the CSV and the bag as they are made (memory does not grow
/// with the run's length: `scenario::execute_streamed`).
fn run_streamed(
    args: &Args,
    setup: &setup::Setup,
    strategy: Option<Strategy>,
    label: &str,
    several: bool,
    inputs: Option<&[(f64, f64)]>,
) -> Result<scenario::Run, Error> {
    let mut csv = match &args.output_csv {
        Some(path) => {
            let path = if several {
                report::suffixed(path, label)
            } else {
                path.clone()
            };
            let file =
                std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            let mut writer = std::io::BufWriter::new(file);
            writer
                .write_all(runner::CSV_HEADER.as_bytes())
                .map_err(|e| format!("{}: {e}", path.display()))?;
            Some((writer, path))
        }
        None => None,
    };
    let mut bag = match &args.bag {
        Some(directory) => {
            let directory = if several {
                let mut name = directory.as_os_str().to_os_string();
                name.push(format!("-{label}"));
                PathBuf::from(name)
            } else {
                directory.clone()
            };
            let onset_s = scenario::disturbance(setup)?.1;
            Some(bag_record::RunBag::create(
                &directory,
                setup,
                label,
                onset_s,
                &setup.scenario,
            )?)
        }
        None => None,
    };
    let mut line = String::new();
    let run = scenario::execute_streamed(
        setup,
        strategy,
        inputs,
        scenario::STREAMED_KEEP_SAMPLES,
        &mut |sample| {
            if let Some((writer, path)) = &mut csv {
                line.clear();
                runner::push_csv_row(&mut line, sample);
                writer
                    .write_all(line.as_bytes())
                    .map_err(|e| format!("{}: {e}", path.display()))?;
            }
            if let Some(bag) = &mut bag {
                bag.write(sample)?;
            }
            Ok(())
        },
    )?;
    if let Some((writer, path)) = csv {
        writer
            .into_inner()
            .map_err(|e| e.into_error())
            .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    if let Some(bag) = bag {
        bag.finish()?;
    }
    Ok(run)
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
