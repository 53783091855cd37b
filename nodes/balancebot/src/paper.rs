//! The paper's published numbers, Tables 4 and 5, keyed by strategy: a controller the paper
//! does not have simply has no value here, and is shown without brackets.

use controller::Strategy;

/// One row of Tables 4–5: a metric and the paper's value per controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PaperRow {
    /// The metric as the tables print it, e.g. `settling time (s)`.
    pub metric: &'static str,
    pub values: [(Strategy, f64); 4],
}

/// Tables 4 or 5.
pub type PaperTable = [PaperRow; 5];

const fn row(metric: &'static str, pd: f64, lqr: f64, smc: f64, flc: f64) -> PaperRow {
    PaperRow {
        metric,
        values: [
            (Strategy::PD, pd),
            (Strategy::LQR, lqr),
            (Strategy::SMC, smc),
            (Strategy::FLC, flc),
        ],
    }
}

/// Table 4: linear distance position x (times in s, limits in cm).
pub const TABLE_4: PaperTable = [
    row("rise time (s)", 2.0, 0.2, 0.5, 0.5),
    row("settling time (s)", 6.0, 2.0, 1.8, 1.2),
    row("steady-state error", 0.0, 0.0, 0.0, 0.0),
    row("upper limit", 1.52, 1.00, 0.27, 0.09),
    row("lower limit", 0.00, -1.42, 0.00, 0.00),
];

/// Table 5: angular position θ (times in s, limits in rad; the paper's "cm" label is a typo).
pub const TABLE_5: PaperTable = [
    row("rise time (s)", 0.2, 0.1, 0.1, 0.1),
    row("settling time (s)", 2.5, 1.5, 1.5, 1.25),
    row("steady-state error", 0.0, 0.0, 0.0, 0.0),
    row("upper limit", 0.98, 1.00, 0.14, 0.01),
    row("lower limit", -0.10, -1.00, 0.00, 0.00),
];

/// The paper's value of the metric whose name starts with `metric` for `strategy`, if it has one.
pub fn value(table: &PaperTable, metric: &str, strategy: Strategy) -> Option<f64> {
    table
        .iter()
        .find(|row| row.metric.starts_with(metric))?
        .values
        .iter()
        .find(|(s, _)| *s == strategy)
        .map(|(_, v)| *v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_found_by_strategy_not_position() {
        assert_eq!(value(&TABLE_4, "settling time", Strategy::FLC), Some(1.2));
        assert_eq!(value(&TABLE_5, "lower limit", Strategy::LQR), Some(-1.0));
        assert_eq!(value(&TABLE_5, "peak deviation", Strategy::PD), None);
    }
}
