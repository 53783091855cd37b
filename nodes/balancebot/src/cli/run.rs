//! `balancebot run`: the node processes of a scenario over DDS, as `ros2 launch` would start
//! them, on the simulated plant or on a robot (`--hw DEVICE`).

use super::{ConfigArgs, Error, strategy, strategy_parser};
use crate::launch::{self, LaunchOptions, PlantSide, TimeMode};
use crate::{report, setup};
use std::path::PathBuf;
use std::time::Duration;

#[derive(clap::Args)]
pub struct Args {
    /// Control law (any registered one).
    #[arg(long, default_value = "lqr", value_parser = strategy_parser(&[]))]
    controller: String,
    /// Run against a robot instead of plant_sim: the serial device of its microcontroller
    /// (e.g. /dev/ttyACM0, or the --link path of an mcu_emulator), through the hw_bridge
    /// node. Real time only.
    #[arg(long, value_name = "DEVICE")]
    hw: Option<PathBuf>,
    /// With --hw: send the scenario's disturbance to the microcontroller as the HIL-only
    /// frame, so an mcu_emulator applies the push (a real robot ignores it).
    #[arg(long, requires = "hw")]
    hil_disturbance: bool,
    /// The plant model (plant_sim's, and the preset meant for it), preset, scenario and
    /// parameter files, as for `sim`.
    #[command(flatten)]
    config: ConfigArgs,
    /// Time mode: `lockstep` (sim time, one control period per command, deterministic) or
    /// `realtime` (wall clock at the control rate). Default: lockstep on plant_sim, realtime
    /// with --hw (the only mode hardware has).
    #[arg(long, value_enum)]
    time: Option<TimeMode>,
    /// Folder for the run's parameter files, node logs and trajectory (default
    /// bags/<run-id>.run, beside the bag folder bags/<run-id>).
    #[arg(long, value_name = "DIR")]
    run_dir: Option<PathBuf>,
    /// How long the nodes may take to connect, s.
    #[arg(long, default_value_t = 20.0)]
    discovery_timeout_s: f64,
    /// Copy the plant's trajectory CSV (t,x,x_dot,theta,theta_dot,voltage) here.
    #[arg(long, value_name = "FILE")]
    output_csv: Option<PathBuf>,
    /// Output format of the metric table.
    #[arg(long, value_enum, default_value = "markdown")]
    format: report::Format,
    /// Record the run into this bag folder (default: bags/<run-id>, or DIR/bag with
    /// --run-dir DIR).
    #[arg(long, value_name = "DIR")]
    bag: Option<PathBuf>,
    /// Do not start the recorder (no bag).
    #[arg(long)]
    no_record: bool,
    /// The controller node binary to start instead of `controller` beside this one (one
    /// built with extra controllers).
    #[arg(long, value_name = "FILE")]
    controller_node: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), Error> {
    crate::interrupt::install().map_err(|e| format!("signal handlers: {e}"))?;
    let plant = match args.hw {
        None => PlantSide::Sim,
        Some(port) => PlantSide::Hw {
            port,
            forward_disturbance: args.hil_disturbance,
        },
    };
    let time = args.time.unwrap_or(match plant {
        PlantSide::Sim => TimeMode::Lockstep,
        PlantSide::Hw { .. } => TimeMode::Realtime,
    });
    let setup = setup::load(&args.config.choices()).map_err(|e| e.to_string())?;
    let strategy = strategy(&args.controller)?;
    // A run over DDS keeps the plant's whole trajectory: plant_sim writes it when it stops,
    // and this command reads it back for its report.
    crate::compare::check_kept_length(
        &setup,
        "`balancebot run` keeps the plant's trajectory for its report",
        "",
    )?;
    let run_id = launch::run_id(&setup, strategy);
    // the bag folder holds only what rosbag2 writes; the run's other files go beside it
    let bag = match (&args.bag, &args.run_dir) {
        _ if args.no_record => None,
        (Some(bag), _) => Some(bag.clone()),
        (None, Some(dir)) => Some(dir.join("bag")),
        (None, None) => Some(PathBuf::from("bags").join(&run_id)),
    };
    let run_dir = args
        .run_dir
        .unwrap_or_else(|| PathBuf::from("bags").join(format!("{run_id}.run")));
    let options = LaunchOptions {
        strategy,
        time,
        plant,
        run_dir: run_dir.clone(),
        discovery_timeout: Duration::from_secs_f64(args.discovery_timeout_s.max(0.1)),
        bin_dir: launch::default_bin_dir(),
        controller_node: args.controller_node,
        bag_dir: bag.clone(),
    };
    let run = launch::launch(&setup, &options)?;
    if let Some(path) = args.output_csv {
        std::fs::write(&path, run.trajectory.to_csv())
            .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    print!(
        "{}",
        report::render(&setup, std::slice::from_ref(&run), args.format)?
    );
    eprintln!("balancebot run: files in {}", run_dir.display());
    if let Some(bag) = bag {
        eprintln!("balancebot run: bag {}", bag.display());
    }
    Ok(())
}
