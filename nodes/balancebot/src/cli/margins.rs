//! `balancebot margins`: each controller's loop broken at the plant input — gain, phase and
//! delay margins, closed-loop poles, Bode and Nyquist plots.

use super::{ConfigArgs, Error, strategy, strategy_parser};
use crate::{margins, setup};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// The controllers (default: every registered one).
    #[arg(long, value_delimiter = ',', value_parser = strategy_parser(&[]))]
    controllers: Vec<String>,
    /// Print one JSON object (the loops' matrices, every crossover, the frequency response)
    /// instead of the table.
    #[arg(long)]
    json: bool,
    /// Write bode.svg/.png and nyquist.svg/.png into DIR (created if missing).
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), Error> {
    let setup = setup::load(&args.config.choices()).map_err(|e| e.to_string())?;
    let strategies = if args.controllers.is_empty() {
        setup.controller.strategies()
    } else {
        args.controllers
            .iter()
            .map(|name| strategy(name))
            .collect::<Result<_, _>>()?
    };
    let report = margins::analyse(&setup, &strategies)?;
    if args.json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        println!("{text}");
    } else {
        print!("{}", report.to_text());
    }
    if let Some(dir) = &args.plots {
        let files = margins::plots::write(&report, dir)?;
        for file in files {
            eprintln!("balancebot margins: wrote {}", file.display());
        }
    }
    Ok(())
}
