//! What `sweep`, `montecarlo`, `roa` and `robustness` share on the command line.

use super::{ConfigArgs, Error, strategy_parser};
use crate::robustness::{self, RunOptions};
use lab::config::Configurator;
use lab::results::{self, Header};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Clone, Debug)]
pub struct BatchArgs {
    /// The controllers (comma-separated), or `all` for every registered one (the default).
    #[arg(long = "controller", value_delimiter = ',', value_parser = strategy_parser(&["all"]))]
    pub controllers: Vec<String>,
    /// Threads (default: one per core). The results do not depend on it.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// No progress bar (it is off anyway when stderr is not a terminal).
    #[arg(long)]
    pub quiet: bool,
}

impl BatchArgs {
    pub fn options(&self) -> RunOptions {
        RunOptions {
            threads: self.threads,
            progress: !self.quiet,
        }
    }

    /// The controllers asked for, by name.
    pub fn controllers(&self, configurator: &Configurator) -> Vec<String> {
        if self.controllers.is_empty() || self.controllers.iter().any(|c| c == "all") {
            configurator
                .nominal()
                .controller
                .strategies()
                .iter()
                .map(|s| s.name().to_string())
                .collect()
        } else {
            self.controllers.clone()
        }
    }
}

/// Where a job's results go, and whether it continues a file.
#[derive(clap::Args, Clone, Debug)]
pub struct OutputArgs {
    /// The results folder: results.jsonl, results.csv, summary.md, plots (default
    /// bags/<command>-<UTC time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Run only the I-th of N equal slices of the runs (0-based), e.g. one task of a Slurm
    /// array; `balancebot merge` joins the N results files into the single-machine result.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Continue a stopped job from its results file (the job and configuration come from the
    /// file: give no other job options).
    #[arg(long, value_name = "RESULTS.jsonl")]
    pub resume: Option<PathBuf>,
}

/// The command line, for reports.
pub fn command_line() -> String {
    std::env::args()
        .skip(1)
        .fold("balancebot".to_string(), |line, a| {
            if a.contains([' ', '*', '?', '\'']) {
                format!("{line} '{a}'")
            } else {
                line + " " + &a
            }
        })
}

/// Runs a job (new, or resumed) and writes its summary unless it is a shard.
pub fn run_job(
    kind: &str,
    make: impl FnOnce(&Configurator) -> Result<lab::job::Job, String>,
    config: &ConfigArgs,
    batch: &BatchArgs,
    output: &OutputArgs,
    job_options_given: bool,
) -> Result<(), Error> {
    let (header, configurator, jsonl, resume) = match &output.resume {
        Some(file) => {
            if job_options_given || output.shard.is_some() || output.out.is_some() {
                return Err(format!(
                    "--resume {}: the job, its shard and its folder come from the file; give no other job options",
                    file.display()
                ));
            }
            let (header, _) = results::scan(file)?;
            if header.kind != kind {
                return Err(format!(
                    "{}: the results of a {}, not of a {kind}",
                    file.display(),
                    header.kind
                ));
            }
            let configurator = robustness::configurator_of(&header)?;
            (header, configurator, file.clone(), true)
        }
        None => {
            let shard = robustness::shard(output.shard.as_deref())?;
            let configurator = robustness::configurator(&config.choices())?;
            let job = make(&configurator)?;
            let header = Header::new(kind, job, robustness::snapshot(&configurator), shard);
            let dir = output
                .out
                .clone()
                .unwrap_or_else(|| robustness::default_dir(kind));
            let jsonl = results::paths(&dir).0;
            (header, configurator, jsonl, false)
        }
    };
    robustness::run_into(&header, &configurator, &jsonl, resume, &batch.options())?;
    report(&header, &jsonl)
}

/// The summary of a complete results file, or where a shard's went.
pub fn report(header: &Header, jsonl: &Path) -> Result<(), Error> {
    let dir = jsonl.parent().unwrap_or(Path::new("."));
    if let Some(shard) = header.shard {
        eprintln!(
            "balancebot {}: shard {}/{} (runs {}..{}) in {}; join the shards with `balancebot merge --out DIR SHARD.jsonl…`",
            header.kind,
            shard.index,
            shard.count,
            header.first,
            header.end,
            jsonl.display()
        );
        return Ok(());
    }
    let md = robustness::finish(dir, jsonl, header, &command_line())?;
    print!("{md}");
    eprintln!(
        "balancebot {}: {} runs in {}, summary in {}",
        header.kind,
        header.total,
        jsonl.display(),
        dir.join("summary.md").display()
    );
    Ok(())
}
