//! `balancebot merge`: joins the shards of a job into the single-machine result.

use super::Error;
use lab::results;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The results folder to write (results.jsonl, results.csv, summary, plots).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The shards' results files (any order), every shard of the job once.
    #[arg(required = true, value_name = "SHARD.jsonl")]
    shards: Vec<PathBuf>,
}

pub fn run(args: Args) -> Result<(), Error> {
    let jsonl = results::paths(&args.out).0;
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let header = results::merge(&args.shards, &jsonl)?;
    super::lab_args::report(&header, &jsonl)
}
