//! Runs a slice of a job's indices on every core and hands the records over in index order.
//!
//! The indices are cut into chunks of [`CHUNK`] runs; a *wave* of chunks (a few per thread)
//! runs in parallel (rayon), and its records are handed to the sink in order before the next
//! wave starts. So memory stays flat whatever the job's size, the output does not depend on
//! the thread count, and a stop request (SIGINT) ends the job after the wave in flight with
//! every finished run handed over.

use crate::batch::{Pool, Prepared, run_batch};
use crate::config::{CONTROLLER_NODE, Configurator};
use crate::job::Job;
use crate::results::Record;
use rayon::prelude::*;
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::ops::Range;

/// Runs per chunk: 4 lanes × 8.
pub const CHUNK: u64 = 32;
/// Chunks per thread in a wave.
const CHUNKS_PER_THREAD: u64 = 4;

thread_local! {
    static POOL: RefCell<Pool> = RefCell::new(Pool::default());
}

/// How a job ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Completion {
    /// Every run of the range.
    Done,
    /// Stopped on request; runs up to `next` (exclusive) were handed over.
    Stopped { next: u64 },
}

/// What the caller watches and can stop.
pub struct Control<'a> {
    /// Called with the number of runs just finished (from any thread).
    pub progress: &'a (dyn Fn(u64) + Sync),
    /// Asked between waves; `true` stops the job.
    pub stop: &'a (dyn Fn() -> bool + Sync),
}

impl Control<'_> {
    /// No progress, no stop.
    pub fn none() -> Control<'static> {
        Control {
            progress: &|_| {},
            stop: &|| false,
        }
    }
}

/// The records of runs `range` of the job, in order.
fn run_chunk(job: &Job, configurator: &Configurator, range: Range<u64>) -> Vec<Record> {
    let mut specs = Vec::with_capacity((range.end - range.start) as usize);
    let mut prepared = Vec::new();
    let mut slot_of = Vec::new();
    for index in range {
        let spec = job.run(index);
        let (sample, controller, values, ready) = match spec {
            Err(e) => (index, String::new(), BTreeMap::new(), Err(e)),
            Ok(spec) => {
                let values: BTreeMap<String, f64> =
                    spec.overrides.iter().map(|o| (o.name(), o.value)).collect();
                let ready = prepare(configurator, &spec.controller, spec.sample, &spec.overrides);
                (spec.sample, spec.controller, values, ready)
            }
        };
        match ready {
            Ok(p) => {
                slot_of.push(Some(prepared.len()));
                prepared.push(p);
                specs.push((index, sample, controller, values, None));
            }
            Err(e) => {
                slot_of.push(None);
                specs.push((index, sample, controller, values, Some(e)));
            }
        }
    }
    let mut outcomes = POOL
        .with(|pool| run_batch(&prepared, configurator, &mut pool.borrow_mut()))
        .into_iter()
        .map(Some)
        .collect::<Vec<_>>();
    specs
        .into_iter()
        .zip(slot_of)
        .map(|((index, sample, controller, values, error), slot)| {
            let outcome = match (error, slot) {
                (Some(e), _) => Err(e),
                (None, Some(s)) => outcomes[s].take().expect("one outcome per run"),
                (None, None) => Err("not run".into()),
            };
            Record::new(index, sample, controller, values, outcome)
        })
        .collect()
}

/// A run ready to simulate: its strategy, configuration and controller key.
pub fn prepare(
    configurator: &Configurator,
    controller: &str,
    sample: u64,
    overrides: &[crate::config::Override],
) -> Result<Prepared, String> {
    let strategy = controller::registry::strategy(controller).ok_or_else(|| {
        format!(
            "unknown controller '{controller}'; registered: {}",
            controller::registry::names()
        )
    })?;
    let config = configurator.configure(overrides)?;
    let mut key = format!("{}|{controller}", configurator.id());
    for o in overrides.iter().filter(|o| o.node == CONTROLLER_NODE) {
        key.push('|');
        key.push_str(&o.to_param());
    }
    Ok(Prepared {
        strategy,
        config,
        sample,
        controller_key: key,
    })
}

/// Runs `range` of `job`'s indices on `threads` threads (`None`: every core), handing each
/// wave's records to `sink` in index order.
pub fn execute(
    job: &Job,
    configurator: &Configurator,
    range: Range<u64>,
    threads: Option<usize>,
    control: &Control<'_>,
    sink: &mut dyn FnMut(&[Record]) -> Result<(), String>,
) -> Result<Completion, String> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        builder = builder.num_threads(n.max(1));
    }
    let pool = builder.build().map_err(|e| format!("thread pool: {e}"))?;
    let wave_runs = CHUNK * CHUNKS_PER_THREAD * pool.current_num_threads() as u64;
    let mut next = range.start;
    while next < range.end {
        if (control.stop)() {
            return Ok(Completion::Stopped { next });
        }
        let wave_end = (next + wave_runs).min(range.end);
        let chunks: Vec<Range<u64>> = (next..wave_end)
            .step_by(CHUNK as usize)
            .map(|s| s..(s + CHUNK).min(wave_end))
            .collect();
        let records: Vec<Vec<Record>> = pool.install(|| {
            chunks
                .into_par_iter()
                .map(|chunk| {
                    let n = chunk.end - chunk.start;
                    let out = run_chunk(job, configurator, chunk);
                    (control.progress)(n);
                    out
                })
                .collect()
        });
        for chunk in &records {
            sink(chunk)?;
        }
        next = wave_end;
    }
    Ok(Completion::Done)
}
