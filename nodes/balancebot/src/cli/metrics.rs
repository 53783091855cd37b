//! `balancebot metrics`: the metrics of one column of a CSV file.

use super::Error;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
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
}

pub fn run(args: Args) -> Result<(), Error> {
    let origin = args.input_csv.display().to_string();
    let text = std::fs::read_to_string(&args.input_csv).map_err(|e| format!("{origin}: {e}"))?;
    let json = crate::report::csv_metrics(
        &text,
        &origin,
        &args.signal,
        args.step,
        args.yfinal,
        args.t0,
        args.reference,
    )?;
    println!("{json}");
    Ok(())
}
