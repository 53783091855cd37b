//! `table4_x.csv` and `table5_theta.csv`: this run's metrics beside the paper's.

use super::metrics_of;
use crate::format::trimmed;
use crate::metrics::ResponseMetrics;
use crate::paper::{self, PaperTable};
use crate::scenario::Run;
use std::fmt::Write as _;

/// Which signal a table is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TableSignal {
    /// Table 4, x in cm.
    Position,
    /// Table 5, θ in rad.
    Tilt,
}

impl TableSignal {
    pub fn paper(self) -> &'static PaperTable {
        match self {
            TableSignal::Position => &paper::TABLE_4,
            TableSignal::Tilt => &paper::TABLE_5,
        }
    }

    /// The file it is written to.
    pub fn file_name(self) -> &'static str {
        match self {
            TableSignal::Position => "table4_x.csv",
            TableSignal::Tilt => "table5_theta.csv",
        }
    }

    fn metrics(self, run: &Run) -> &ResponseMetrics {
        match self {
            TableSignal::Position => &metrics_of(run).position,
            TableSignal::Tilt => &metrics_of(run).tilt,
        }
    }

    fn unit(self) -> &'static str {
        match self {
            TableSignal::Position => "cm",
            TableSignal::Tilt => "rad",
        }
    }

    fn scale(self) -> f64 {
        match self {
            TableSignal::Position => 100.0,
            TableSignal::Tilt => 1.0,
        }
    }
}

/// One row per metric; per controller this run's value and the paper's (empty where the paper
/// has none, for that metric or for that controller, or where the signal did not settle).
pub fn table_csv(runs: &[Run], signal: TableSignal) -> String {
    let u = signal.unit();
    let s = signal.scale();
    let mut out = String::from("metric,unit");
    for run in runs {
        let _ = write!(out, ",{0},{0}_paper", run.label());
    }
    out.push('\n');
    type Row = (
        &'static str,
        &'static str,
        String,
        fn(&ResponseMetrics, f64) -> Option<f64>,
    );
    let rows: [Row; 11] = [
        ("rise_time", "rise time", "s".into(), |m, _| m.rise_time_s),
        ("settling_time", "settling time", "s".into(), |m, _| {
            m.settling_time_s
        }),
        (
            "steady_state_error",
            "steady-state error",
            u.into(),
            |m, s| Some(m.steady_state_error * s),
        ),
        ("upper_limit", "upper limit", u.into(), |m, s| {
            Some(m.upper_limit * s)
        }),
        ("lower_limit", "lower limit", u.into(), |m, s| {
            Some(m.lower_limit * s)
        }),
        ("peak_deviation", "", u.into(), |m, s| {
            Some(m.peak_deviation * s)
        }),
        ("peak_time", "", "s".into(), |m, _| Some(m.peak_time_s)),
        ("overshoot", "", "%".into(), |m, _| {
            Some(m.overshoot_percent)
        }),
        ("iae", "", format!("{u}*s"), |m, s| Some(m.iae * s)),
        ("ise", "", format!("{u}^2*s"), |m, s| Some(m.ise * s * s)),
        ("itae", "", format!("{u}*s^2"), |m, s| Some(m.itae * s)),
    ];
    for (key, paper_name, unit, get) in rows {
        let _ = write!(out, "{key},{unit}");
        for run in runs {
            let ours = get(signal.metrics(run), s);
            let theirs = match (paper_name, run.strategy) {
                ("", _) | (_, None) => None,
                (name, Some(strategy)) => paper::value(signal.paper(), name, strategy),
            };
            let _ = write!(out, ",{},{}", trimmed(ours), trimmed(theirs));
        }
        out.push('\n');
    }
    out
}
