//! `balancebot model`: the plant linearised at upright, beside the paper's eq. 5/6.

use super::{ConfigArgs, Error};
use crate::setup;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<(), Error> {
    let setup = setup::load(&args.config.choices()).map_err(|e| e.to_string())?;
    let analysis = crate::model::analyse(&setup)?;
    if args.json {
        let text = serde_json::to_string_pretty(&analysis).map_err(|e| e.to_string())?;
        println!("{text}");
    } else {
        print!("{}", analysis.to_text());
    }
    Ok(())
}
