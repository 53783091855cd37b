//! `balancebot flc-surface`: the fuzzy controller's rule surface (the paper's Fig. 13).

use super::{ConfigArgs, Error};
use crate::setup;
use controller::flc::{Flc, FlcConfig};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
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
}

pub fn run(args: Args) -> Result<(), Error> {
    if args.csv.is_none() && args.svg.is_none() {
        return Err("give --csv FILE and/or --svg FILE".into());
    }
    let setup = setup::load(&args.config.choices()).map_err(|e| e.to_string())?;
    let c = &setup.controller;
    let flc = Flc::new(c.builtin::<FlcConfig>(), c.voltage_limit_v)
        .map_err(|e| format!("controller.flc: {e}"))?;
    let surface = flc.rule_surface(args.grid);
    if let Some(path) = args.csv {
        std::fs::write(&path, surface.to_csv()).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    if let Some(path) = args.svg {
        std::fs::write(&path, surface.to_svg()).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}
