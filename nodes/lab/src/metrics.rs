//! The metrics of one run, computed from its recorded rows in two tight passes.
//!
//! These are the definitions of `balancebot::metrics::response_metrics` and `voltage_metrics`
//! with the options `balancebot sim` uses (reference 0, settling band 2 % of the peak
//! deviation, rise between 10 % and 90 %, a 0.5 s final window, times from the disturbance
//! onset), evaluated in the same order of floating-point operations, so they give the same
//! bits (tested against `balancebot::scenario::execute`'s metrics in
//! `nodes/balancebot/tests/lab.rs`). They are here, and not called from there, because this
//! crate must not depend on the command line's, and because the general functions (any
//! options, any sample source, through callbacks) cost 0.8 ms per 10 s run, more than the run.
//!
//! Sample `k` is at `t_k = 0 + k·period` (the runner's clock).

use serde::{Deserialize, Serialize};

/// How far before the onset a sample may lie and still count as at it, s.
const ONSET_TOLERANCE_S: f64 = 1e-9;
const SATURATION_MARGIN: f64 = 1e-9;
/// The settling band: this fraction of the peak deviation.
pub const SETTLING_FRACTION: f64 = 0.02;
const RISE_LOW: f64 = 0.1;
const RISE_HIGH: f64 = 0.9;
const STEADY_STATE_WINDOW_S: f64 = 0.5;

/// A disturbance response (times after the onset), as `balancebot::metrics::ResponseMetrics`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Response {
    pub peak_deviation: f64,
    pub peak_time_s: f64,
    pub rise_time_s: Option<f64>,
    pub settling_band: f64,
    pub settling_time_s: Option<f64>,
    pub steady_state_error: f64,
    pub upper_limit: f64,
    pub lower_limit: f64,
    pub overshoot_percent: f64,
    pub iae: f64,
    pub ise: f64,
    pub itae: f64,
}

/// Control effort, as `balancebot::metrics::VoltageMetrics`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Effort {
    pub peak_abs_voltage_v: f64,
    pub peak_time_s: f64,
    pub saturated_time_s: f64,
}

#[inline(always)]
fn time(k: usize, period_s: f64) -> f64 {
    0.0 + k as f64 * period_s
}

/// The response of `values` (one per period from t = 0) from `onset_s`; `None` when no sample
/// lies at or after the onset (a run that fell before its disturbance).
pub fn response(values: &[f64], period_s: f64, onset_s: f64) -> Option<Response> {
    let t0 = onset_s;
    let after_onset = |t: f64| (t - t0).max(0.0);
    let first = (0..values.len()).find(|&k| time(k, period_s) >= t0 - ONSET_TOLERANCE_S)?;
    let analysed = &values[first..];
    let mut peak_seen = f64::NEG_INFINITY;
    let mut peak_deviation = 0.0;
    let mut peak_t = 0.0;
    let mut upper = f64::NEG_INFINITY;
    let mut lower = f64::INFINITY;
    let mut opposite_of_positive: f64 = 0.0;
    let mut opposite_of_negative: f64 = 0.0;
    let (mut iae, mut ise, mut itae) = (-0.0, -0.0, -0.0);
    let mut previous: Option<(f64, f64, f64, f64)> = None;
    for (j, &value) in analysed.iter().enumerate() {
        let t = time(first + j, period_s);
        let e = value - 0.0;
        let magnitude = e.abs();
        if magnitude > peak_seen {
            peak_seen = magnitude;
            peak_deviation = e;
            peak_t = t;
        }
        upper = upper.max(value);
        lower = lower.min(value);
        opposite_of_positive = opposite_of_positive.max(-e);
        opposite_of_negative = opposite_of_negative.max(e);
        let now = (t, magnitude, e * e, after_onset(t) * magnitude);
        if let Some((previous_t, abs_e, square_e, weighted_e)) = previous {
            let dt = t - previous_t;
            iae += 0.5 * (now.1 + abs_e) * dt;
            ise += 0.5 * (now.2 + square_e) * dt;
            itae += 0.5 * (now.3 + weighted_e) * dt;
        }
        previous = Some(now);
    }
    let peak_magnitude = peak_deviation.abs();
    let peak_side = if peak_deviation < 0.0 { -1.0 } else { 1.0 };
    let band = SETTLING_FRACTION * peak_magnitude;
    let last_t = time(values.len() - 1, period_s);
    let window_start = last_t - STEADY_STATE_WINDOW_S;
    // The second pass of balancebot::metrics, by the shortest way to the same samples: the
    // last sample outside the band (from the end), the first reaching each rise level (from
    // the start), and the final window (its own samples, in order).
    let last_outside: Option<(usize, f64)> = analysed
        .iter()
        .rposition(|&v| (v - 0.0).abs() > band)
        .map(|j| (j, time(first + j, period_s)));
    let reaching = |fraction: f64| {
        analysed
            .iter()
            .position(|&v| peak_side * (v - 0.0) >= fraction * peak_magnitude)
            .map(|j| time(first + j, period_s))
    };
    let reaching_low = reaching(RISE_LOW);
    let reaching_high = reaching(RISE_HIGH);
    // times increase, so the window's first sample is a partition point
    let (mut lo, mut hi) = (0, analysed.len());
    while lo < hi {
        let mid = (lo + hi) / 2;
        if time(first + mid, period_s) >= window_start {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    let window_first = (lo < analysed.len()).then_some(lo);
    let mut window: Option<(f64, f64, f64, f64, f64)> = None;
    if let Some(j0) = window_first {
        for (j, &value) in analysed.iter().enumerate().skip(j0) {
            let t = time(first + j, period_s);
            let e = value - 0.0;
            match &mut window {
                None => window = Some((t, e, t, e, -0.0)),
                Some((_, _, previous_t, previous_e, sum)) => {
                    *sum += 0.5 * (e + *previous_e) * (t - *previous_t);
                    *previous_t = t;
                    *previous_e = e;
                }
            }
        }
    }
    let settling_time_s = match last_outside {
        None => Some(0.0),
        Some((j, _)) if j == analysed.len() - 1 => None,
        Some((_, t)) => Some(after_onset(t)),
    };
    let rise_time_s = last_outside
        .and(reaching_low.zip(reaching_high))
        .map(|(l, h)| h - l);
    let steady_state_error = match window {
        Some((first_t, first_e, last_t, _, sum)) => {
            let span = last_t - first_t;
            if span > 0.0 { sum / span } else { first_e }
        }
        None => 0.0,
    };
    let overshoot_percent = if peak_magnitude > 0.0 {
        let opposite = if peak_side > 0.0 {
            opposite_of_positive
        } else {
            opposite_of_negative
        };
        100.0 * opposite / peak_magnitude
    } else {
        0.0
    };
    Some(Response {
        peak_deviation,
        peak_time_s: after_onset(peak_t),
        rise_time_s,
        settling_band: band,
        settling_time_s,
        steady_state_error,
        upper_limit: upper,
        lower_limit: lower,
        overshoot_percent,
        iae,
        ise,
        itae,
    })
}

/// Peak |V| and the time at the limit of `voltages` (one per period from t = 0).
pub fn effort(voltages: &[f64], period_s: f64, limit_v: Option<f64>) -> Effort {
    let saturated = |v: f64| limit_v.is_some_and(|l| v.abs() >= l * (1.0 - SATURATION_MARGIN));
    let mut peak: (f64, f64, f64) = (f64::NEG_INFINITY, 0.0, 0.0);
    let mut saturated_time_s = -0.0;
    let mut previous: Option<(f64, bool)> = None;
    for (k, &v) in voltages.iter().enumerate() {
        let t = time(k, period_s);
        if v.abs() > peak.0 {
            peak = (v.abs(), v, t);
        }
        if let Some((previous_t, true)) = previous {
            saturated_time_s += t - previous_t;
        }
        previous = Some((t, saturated(v)));
    }
    Effort {
        peak_abs_voltage_v: peak.1.abs(),
        peak_time_s: peak.2,
        saturated_time_s,
    }
}
