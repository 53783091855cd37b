//! One configured run: builds plant, controller and disturbance from a [`Setup`], runs them in
//! lockstep and measures the response.

use crate::metrics::{self, ResponseMetrics, ResponseOptions, SampleSource, VoltageMetrics};
use crate::model;
use crate::runner::{self, Sample, Trajectory};
use crate::setup::Setup;
use controller::Strategy;
use controller::supervisor::Supervisor;
use controller::switching::SwitchingController;
use disturbance::{Disturbance, ProfileKind};
use plant_sim::simulator::Simulator;
use serde::Serialize;

/// The bumpless transfer's time constant of an in-process run, s. It never switches, so the
/// value only matters after a safety cutoff ends (the controller node's default).
const BUMPLESS_TIME_CONSTANT_S: f64 = 0.1;

/// Metrics of the three signals the paper's tables talk about.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RunMetrics {
    /// Tilt θ, rad, reference 0.
    pub tilt: ResponseMetrics,
    /// Position x, m, reference 0.
    pub position: ResponseMetrics,
    /// Applied motor voltage.
    pub voltage: VoltageMetrics,
}

/// A finished run.
#[derive(Clone, Debug)]
pub struct Run {
    /// `None` for an open-loop run.
    pub strategy: Option<Strategy>,
    pub trajectory: Trajectory,
    /// When the disturbance starts (metrics are measured from here), s.
    pub disturbance_onset_s: f64,
    /// The metrics, or why there are none: a run that ends before its disturbance's onset
    /// (an open-loop input shorter than the scenario's onset, a duration shorter than it) has
    /// a trajectory but no window to measure. That is reported, never a failure of the run.
    pub metrics: Result<RunMetrics, String>,
}

impl Run {
    /// `pd`, `lqr`, `smc`, `flc`, … or `open-loop`.
    pub fn label(&self) -> &'static str {
        self.strategy.map(Strategy::name).unwrap_or("open-loop")
    }

    /// `PD`, `LQR`, … or `OPEN-LOOP`, for tables and legends.
    pub fn title(&self) -> &'static str {
        self.strategy.map(Strategy::title).unwrap_or("OPEN-LOOP")
    }

    /// The metrics; an error naming the run when it has none.
    pub fn measured(&self) -> Result<&RunMetrics, String> {
        self.metrics
            .as_ref()
            .map_err(|why| format!("{}: no metrics: {why}", self.label()))
    }
}

/// The disturbance of the setup, built, and its onset time.
pub fn disturbance(setup: &Setup) -> Result<(Option<Disturbance>, f64), String> {
    match &setup.disturbance {
        Some(config) if config.profile != ProfileKind::None => {
            let built = config.build().map_err(|e| format!("disturbance: {e}"))?;
            Ok((Some(built), config.start_s.unwrap_or(0.0)))
        }
        _ => Ok((None, 0.0)),
    }
}

/// Runs `setup` with `strategy` (or open loop on `inputs` when `strategy` is `None`), keeping
/// the trajectory.
pub fn execute(
    setup: &Setup,
    strategy: Option<Strategy>,
    inputs: Option<&[(f64, f64)]>,
) -> Result<Run, String> {
    let mut samples = Vec::with_capacity(match (strategy, inputs) {
        (None, Some(rows)) => rows.len(),
        _ => (setup.run.duration_s / setup.controller.control_period_s).round() as usize + 1,
    });
    simulate(setup, strategy, inputs, &mut |sample| {
        samples.push(*sample);
        Ok(())
    })?;
    let trajectory = Trajectory { samples };
    let onset_s = disturbance(setup)?.1;
    let metrics = measure(&trajectory, onset_s, setup.plant.voltage_limit());
    Ok(Run {
        strategy,
        trajectory,
        disturbance_onset_s: onset_s,
        metrics,
    })
}

/// Samples [`execute_streamed`] keeps to measure a run in memory (≈ 14 MB; 200 s at 1 kHz):
/// beyond that it measures by running the loop again.
pub const STREAMED_KEEP_SAMPLES: usize = 200_000;

/// [`execute`] in memory that does not grow with the run's length: each sample goes to `sink`
/// (a CSV or bag writer) as it is made. A run of at most `keep_samples` samples is measured
/// from the samples kept; a longer one by running the same deterministic loop again for each
/// pass of its metrics (θ, x and V on three threads), so the metrics equal [`execute`]'s bit
/// for bit either way, at about three times the computing for a long run. The [`Run`] it
/// returns holds no samples (`trajectory` is empty).
pub fn execute_streamed(
    setup: &Setup,
    strategy: Option<Strategy>,
    inputs: Option<&[(f64, f64)]>,
    keep_samples: usize,
    sink: &mut runner::Sink<'_>,
) -> Result<Run, String> {
    let mut kept = Some(Vec::new());
    simulate(setup, strategy, inputs, &mut |sample| {
        if let Some(samples) = &mut kept {
            if samples.len() < keep_samples {
                samples.push(*sample);
            } else {
                kept = None;
            }
        }
        sink(sample)
    })?;
    let onset_s = disturbance(setup)?.1;
    if let Some(samples) = kept {
        return Ok(Run {
            strategy,
            trajectory: Trajectory::default(),
            disturbance_onset_s: onset_s,
            metrics: measure(
                &Trajectory { samples },
                onset_s,
                setup.plant.voltage_limit(),
            ),
        });
    }
    let options = ResponseOptions {
        t0_s: onset_s,
        ..ResponseOptions::default()
    };
    let again = |pick: fn(&Sample) -> f64| Resimulated {
        setup,
        strategy,
        inputs,
        pick,
    };
    let fail = |signal: &str, e: metrics::MetricsError| format!("metrics of {signal}: {e}");
    let (tilt, position, voltage) = std::thread::scope(|scope| {
        let tilt = scope.spawn(|| {
            metrics::response_metrics_streamed(&mut again(|s| s.state.tilt_rad), &options)
        });
        let position = scope.spawn(|| {
            metrics::response_metrics_streamed(&mut again(|s| s.state.position_m), &options)
        });
        let voltage = metrics::voltage_metrics_streamed(
            &mut again(|s| s.applied_voltage_v),
            setup.plant.voltage_limit(),
        );
        let join = |h: std::thread::ScopedJoinHandle<'_, _>| {
            h.join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        };
        (join(tilt), join(position), voltage)
    });
    let metrics = (|| {
        Ok(RunMetrics {
            tilt: tilt.map_err(|e| fail("theta", e))?,
            position: position.map_err(|e| fail("x", e))?,
            voltage: voltage.map_err(|e| fail("voltage", e))?,
        })
    })();
    Ok(Run {
        strategy,
        trajectory: Trajectory::default(),
        disturbance_onset_s: onset_s,
        metrics,
    })
}

/// One signal of a run, read by running the run again (deterministic: the same bits each time).
struct Resimulated<'a> {
    setup: &'a Setup,
    strategy: Option<Strategy>,
    inputs: Option<&'a [(f64, f64)]>,
    pick: fn(&Sample) -> f64,
}

impl SampleSource for Resimulated<'_> {
    fn replay(&mut self, visit: &mut dyn FnMut(f64, f64)) -> Result<(), String> {
        let pick = self.pick;
        simulate(self.setup, self.strategy, self.inputs, &mut |sample| {
            visit(sample.time_s, pick(sample));
            Ok(())
        })
    }
}

/// Builds plant, controller and disturbance from `setup` and runs them, each sample to `sink`.
fn simulate(
    setup: &Setup,
    strategy: Option<Strategy>,
    inputs: Option<&[(f64, f64)]>,
    sink: &mut runner::Sink<'_>,
) -> Result<(), String> {
    let mut simulator =
        Simulator::from_config(&setup.plant).map_err(|e| format!("plant_sim: {e}"))?;
    let (disturbance, _) = disturbance(setup)?;
    match (strategy, inputs) {
        (Some(strategy), _) => {
            let model = model::linear_model(setup)?;
            // the controller node's loop (safety gate included), as the node runs it
            let switching = SwitchingController::for_strategy(
                setup.controller.clone(),
                strategy,
                model,
                BUMPLESS_TIME_CONSTANT_S,
            )
            .map_err(|e| format!("controller: {e}"))?;
            let mut controller = Supervisor::new(switching);
            runner::run_closed_loop_each(
                &mut simulator,
                &mut controller,
                disturbance.as_ref(),
                setup.controller.control_period_s,
                setup.run.duration_s,
                sink,
            )
        }
        (None, Some(inputs)) => {
            crate::setup::check_input_table(setup, inputs, "the input table")?;
            runner::run_open_loop_each(&mut simulator, inputs, disturbance.as_ref(), sink)
        }
        (None, None) => Err("an open-loop run needs an input table".into()),
    }
}

/// Metrics of θ, x and V of a trajectory, measured from `onset_s`.
pub fn measure(
    trajectory: &Trajectory,
    onset_s: f64,
    voltage_limit_v: Option<f64>,
) -> Result<RunMetrics, String> {
    let t = trajectory.times_s();
    let options = ResponseOptions {
        t0_s: onset_s,
        ..ResponseOptions::default()
    };
    let fail = |signal: &str, e: metrics::MetricsError| format!("metrics of {signal}: {e}");
    Ok(RunMetrics {
        tilt: metrics::response_metrics(&t, &trajectory.tilts_rad(), &options)
            .map_err(|e| fail("theta", e))?,
        position: metrics::response_metrics(&t, &trajectory.positions_m(), &options)
            .map_err(|e| fail("x", e))?,
        voltage: metrics::voltage_metrics(&t, &trajectory.applied_voltages_v(), voltage_limit_v)
            .map_err(|e| fail("voltage", e))?,
    })
}
