//! `balancebot sweep`: a grid over parameter-file keys, for some controllers.

use super::lab_args::{BatchArgs, OutputArgs, run_job};
use super::{ConfigArgs, Error};
use lab::job::{Axis, Job};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// A key to sweep and its values: KEY=START:STOP:COUNT (linear) or KEY=log:START:STOP:COUNT,
    /// KEY a parameter-file key with its node (disturbance.amplitude,
    /// plant_sim.initial_state.tilt_rad, plant_sim.robot.pendulum_mass_kg, controller.lqr.r, …).
    /// Repeat for a grid (the first slowest): two keys give heat maps.
    #[arg(long, value_name = "KEY=START:STOP:COUNT")]
    vary: Vec<String>,
    #[command(flatten)]
    batch: BatchArgs,
    #[command(flatten)]
    output: OutputArgs,
}

pub fn run(args: Args) -> Result<(), Error> {
    let given = !args.vary.is_empty();
    let vary = args.vary.clone();
    let batch = args.batch.clone();
    run_job(
        "sweep",
        |configurator| {
            let axes = vary
                .iter()
                .map(|v| Axis::parse(v))
                .collect::<Result<Vec<_>, _>>()?;
            Job::sweep(batch.controllers(configurator), axes, configurator)
        },
        &args.config,
        &args.batch,
        &args.output,
        given,
    )
}
