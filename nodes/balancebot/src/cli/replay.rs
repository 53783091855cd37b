//! `balancebot replay`: a bag's messages onto DDS, as `ros2 bag play` does.

use super::Error;
use crate::replay::{self, ReplayOptions};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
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
}

pub fn run(args: Args) -> Result<(), Error> {
    replay::replay(&ReplayOptions {
        bag: args.bag,
        rate: args.rate,
        start_offset_s: args.start_offset,
        repeat: args.repeat,
        topics: args.topics,
        clock: args.clock,
        wait_for_subscribers_s: args.wait_for_subscribers_s,
        lockstep: args.lockstep,
        bin_dir: crate::launch::default_bin_dir(),
    })
}
