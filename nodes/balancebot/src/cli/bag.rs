//! `balancebot bag info|recover`: list a bag, rescue a killed recording.

use super::Error;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: BagCommand,
}

#[derive(clap::Subcommand)]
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

pub fn run(args: Args) -> Result<(), Error> {
    let text = match args.command {
        BagCommand::Info { bag } => crate::analyze::info(&bag)?,
        BagCommand::Recover { bag, output } => crate::analyze::recover(&bag, output.as_deref())?,
    };
    print!("{text}");
    Ok(())
}
