//! Response metrics of sampled signals: python-control's `step_info`, and disturbance-response metrics.
//!
//! # Definitions
//! Every function takes sample times `t` (seconds, strictly increasing, any spacing) and values
//! of the same length, all finite; anything else is a [`MetricsError`], never a panic. All
//! metrics are read off the samples: times are sample times (no interpolation between samples)
//! and integrals are trapezoid sums over the samples.
//!
//! ## Step responses: [`step_info`]
//! The same algorithm as python-control 0.10's `step_info` on a time series, so both give the
//! same numbers on the same arrays. `y∞` is [`StepInfoOptions::final_value`], or the last sample
//! when it is `None` — or `0`, because python-control tests the given value for truth and falls
//! back to the last sample for zero. `s = sign(y∞)` (−1, 0 or +1). With `(a, b)` the rise-time
//! limits (default 10 % and 90 %) and `ε` the settling threshold (default 2 %):
//! - `rise_time_s = t[j_b] − t[j_a]`, where `j_f` is the first sample with `s·(y − f·y∞) ≥ 0`;
//!   `None` when either level is never reached (python-control raises an error there);
//! - `settling_time_s = t[k + 1]` with `k` the last sample where `|y/y∞ − 1| ≥ ε` (`t[0]` when
//!   there is none); `None` when `k` is the last sample (python-control gives NaN);
//! - `settling_min`, `settling_max`: `min` / `max` of `y[j_b..]` and `y∞` (`None` without `j_b`);
//! - `overshoot_percent = |100·(max(s·y) − |y∞|)/y∞|` when `|max(s·y)| > |y∞|`, else 0
//!   (python-control takes `|max(s·y)|` there; we do the same);
//! - `undershoot_percent = −100·y[m]/y∞` where `m` is the first argmin of `s·y`, when
//!   `s·y[m] < 0`, else 0;
//! - `peak = |y[p]|`, `peak_time_s = t[p]`, `p` the first argmax of `|y|`;
//! - `steady_state_value = y∞`.
//!
//! ## Disturbance responses: [`response_metrics`]
//! For a signal that starts and ends at a reference `r` (usually 0) and is pushed away from it
//! at the disturbance onset `t0` ([`ResponseOptions`]). Only samples with `t ≥ t0 − 1 ns` are
//! analysed (the nanosecond absorbs rounding in computed sample times), `e = y − r`, and every
//! reported time is a duration **after `t0`**.
//! - `peak_deviation = e[p]`, signed, `p` the first argmax of `|e|`; `peak_time_s = t[p] − t0`;
//! - `settling_band`: the band half-width used, `fraction·|peak_deviation|` (default 2 % of the
//!   peak deviation: the signal ends at the reference, so a band relative to the final value —
//!   python-control's — would be zero) or an absolute value in the signal's unit;
//! - a sample is *outside* the band when `|e| > band`;
//! - `rise_time_s = t[j_b] − t[j_a]` where `j_f` is the first sample whose deviation *on the
//!   peak's side*, `sign(e[p])·e`, reaches `f·|peak_deviation|` (limits `(a, b)`, default 10 % and
//!   90 %; both crossings are at or before the peak). Measuring on the peak's side keeps a small
//!   early swing the other way from starting the clock. `None` when no sample leaves the band
//!   (there is no response to rise);
//! - `settling_time_s = t[k] − t0` with `k` the last sample outside the band; `0` when no sample
//!   is outside; `None` when `k` is the last sample (it has not settled by the end);
//! - `steady_state_error`: the time average (trapezoid) of `e` over the samples in the final
//!   window `t ≥ t_end − steady_state_window_s` (default 0.5 s), clipped to the analysed samples;
//!   with a single sample in the window, that sample's `e`;
//! - `upper_limit = max y`, `lower_limit = min y` (the signal itself, not `e`, as Tables 4–5);
//! - `overshoot_percent = 100·max(0, max(−sign(e[p])·e))/|peak_deviation|`: the largest
//!   excursion on the other side of the reference, relative to the peak deviation; 0 when the
//!   peak deviation is 0;
//! - `iae = ∫|e| dt`, `ise = ∫e² dt`, `itae = ∫(t − t0)·|e| dt`, trapezoids over the analysed
//!   samples (from the first one at or after `t0` to the end).
//!
//! ## Control effort: [`voltage_metrics`]
//! - `peak_abs_voltage_v = |v[p]|`, `p` the first argmax of `|v|`; `peak_time_s = t[p]` (a sample
//!   time, not relative to an onset);
//! - a sample is *saturated* when `|v| ≥ limit·(1 − 10⁻⁹)` (the margin absorbs rounding in a
//!   clamp); `saturated_time_s` sums the hold interval `t[i+1] − t[i]` of each saturated sample
//!   but the last (its hold lies outside the record); both are 0 without a limit.
//!
//! ## Streaming
//! [`response_metrics_streamed`] and [`voltage_metrics_streamed`] compute the same numbers from
//! a [`SampleSource`] that is read through twice, in bounded memory: the first pass validates and
//! finds what needs the whole series (the peak, the limits, the integrals, the last time), the
//! second what depends on those (the band crossings for rise and settling, the final window).
//! The slice functions are these over the slices, so the two cannot disagree.

use serde::{Deserialize, Serialize};
use std::fmt;

/// How far before `t0` a sample may lie and still count as at `t0`, s.
const ONSET_TOLERANCE_S: f64 = 1e-9;
/// Relative margin below the limit at which a voltage counts as saturated.
const SATURATION_MARGIN: f64 = 1e-9;

/// Why metrics could not be computed.
#[derive(Clone, Debug, PartialEq)]
pub enum MetricsError {
    /// No samples at all.
    Empty,
    /// The times and the values differ in length.
    LengthMismatch { times: usize, values: usize },
    /// A time or value is NaN or infinite.
    NonFinite {
        series: &'static str,
        index: usize,
        value: f64,
    },
    /// A sample time is not after the one before it.
    TimeNotIncreasing {
        index: usize,
        previous_s: f64,
        time_s: f64,
    },
    /// An option is out of its range.
    InvalidOption {
        option: &'static str,
        problem: String,
    },
    /// No sample lies at or after the disturbance onset.
    NoSamplesAfterOnset { t0_s: f64, last_time_s: f64 },
    /// The samples could not be read (a streamed source failed).
    Source(String),
}

impl fmt::Display for MetricsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MetricsError::Empty => {
                write!(f, "no samples: metrics need at least one (t, value) pair")
            }
            MetricsError::LengthMismatch { times, values } => {
                write!(
                    f,
                    "{times} sample times but {values} values: the two must have the same length"
                )
            }
            MetricsError::NonFinite {
                series,
                index,
                value,
            } => {
                write!(
                    f,
                    "{series}[{index}] is {value}: every sample must be a finite number"
                )
            }
            MetricsError::TimeNotIncreasing {
                index,
                previous_s,
                time_s,
            } => write!(
                f,
                "t[{index}] = {time_s} s is not after t[{}] = {previous_s} s: sample times must increase strictly",
                index - 1
            ),
            MetricsError::InvalidOption { option, problem } => {
                write!(f, "option {option}: {problem}")
            }
            MetricsError::NoSamplesAfterOnset { t0_s, last_time_s } => write!(
                f,
                "no sample at or after the onset t0 = {t0_s} s (the last is at {last_time_s} s)"
            ),
            MetricsError::Source(problem) => write!(f, "reading the samples: {problem}"),
        }
    }
}

impl std::error::Error for MetricsError {}

/// Options of [`step_info`], with python-control's defaults.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepInfoOptions {
    /// The steady-state value `y∞` (python-control's `yfinal`); `None` (or 0) takes the last sample.
    pub final_value: Option<f64>,
    /// Relative settling band `ε` (python-control's `SettlingTimeThreshold`).
    pub settling_threshold: f64,
    /// Fractions of `y∞` between which the rise time is measured (`RiseTimeLimits`).
    pub rise_time_limits: (f64, f64),
}

impl Default for StepInfoOptions {
    fn default() -> Self {
        StepInfoOptions {
            final_value: None,
            settling_threshold: 0.02,
            rise_time_limits: (0.1, 0.9),
        }
    }
}

/// python-control's `step_info` result, in snake_case with units; `None` where it gives NaN.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    pub rise_time_s: Option<f64>,
    pub settling_time_s: Option<f64>,
    pub settling_min: Option<f64>,
    pub settling_max: Option<f64>,
    pub overshoot_percent: f64,
    pub undershoot_percent: f64,
    pub peak: f64,
    pub peak_time_s: f64,
    pub steady_state_value: f64,
}

/// Step-response characteristics of the samples `(t, y)`, as python-control's `step_info`.
pub fn step_info(
    t: &[f64],
    y: &[f64],
    options: &StepInfoOptions,
) -> Result<StepInfo, MetricsError> {
    check_series(t, y, "y")?;
    let (low, high) = options.rise_time_limits;
    require_finite_option("rise_time_limits", low)?;
    require_finite_option("rise_time_limits", high)?;
    require_finite_option("settling_threshold", options.settling_threshold)?;
    if let Some(v) = options.final_value {
        require_finite_option("final_value", v)?;
    }
    let last = y[y.len() - 1];
    let final_value = match options.final_value {
        Some(v) if v != 0.0 => v,
        _ => last,
    };
    let sign = numpy_sign(final_value);

    let first_reaching = |fraction: f64| {
        y.iter()
            .position(|&v| sign * (v - fraction * final_value) >= 0.0)
    };
    let lower = first_reaching(low);
    let upper = first_reaching(high);
    let rise_time_s = lower.zip(upper).map(|(l, u)| t[u] - t[l]);

    let settled = y
        .iter()
        .rposition(|&v| (v / final_value - 1.0).abs() >= options.settling_threshold)
        .map_or(0, |k| k + 1);
    let settling_time_s = t.get(settled).copied();

    let (settling_min, settling_max) = match upper {
        Some(u) => {
            let tail = &y[u..];
            let min = tail.iter().copied().fold(f64::INFINITY, f64::min);
            let max = tail.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (Some(min.min(final_value)), Some(max.max(final_value)))
        }
        None => (None, None),
    };

    let signed_max = y
        .iter()
        .map(|&v| sign * v)
        .fold(f64::NEG_INFINITY, f64::max);
    let excess = signed_max.abs() - final_value.abs();
    let overshoot_percent = if excess > 0.0 {
        (100.0 * excess / final_value).abs()
    } else {
        0.0
    };

    let undershoot_index = first_argmin(y.iter().map(|&v| sign * v));
    let undershoot_value = y[undershoot_index];
    let undershoot_percent = if sign * undershoot_value < 0.0 {
        -100.0 * undershoot_value / final_value
    } else {
        0.0
    };

    let peak_index = first_argmax(y.iter().map(|v| v.abs()));
    Ok(StepInfo {
        rise_time_s,
        settling_time_s,
        settling_min,
        settling_max,
        overshoot_percent,
        undershoot_percent,
        peak: y[peak_index].abs(),
        peak_time_s: t[peak_index],
        steady_state_value: final_value,
    })
}

/// The settling band of a disturbance response.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SettlingBand {
    /// Half-width `fraction·|peak deviation|`.
    FractionOfPeak(f64),
    /// Half-width in the signal's own unit.
    Absolute(f64),
}

impl Default for SettlingBand {
    fn default() -> Self {
        SettlingBand::FractionOfPeak(0.02)
    }
}

/// Options of [`response_metrics`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResponseOptions {
    /// The disturbance onset: analysis starts here and times are measured from it, s.
    pub t0_s: f64,
    /// The value the signal starts and ends at.
    pub reference: f64,
    pub settling_band: SettlingBand,
    /// Fractions of the peak deviation between which the rise time is measured.
    pub rise_time_limits: (f64, f64),
    /// Length of the final window the steady-state error is averaged over, s.
    pub steady_state_window_s: f64,
}

impl Default for ResponseOptions {
    fn default() -> Self {
        ResponseOptions {
            t0_s: 0.0,
            reference: 0.0,
            settling_band: SettlingBand::default(),
            rise_time_limits: (0.1, 0.9),
            steady_state_window_s: 0.5,
        }
    }
}

impl ResponseOptions {
    fn check(&self) -> Result<(), MetricsError> {
        require_finite_option("t0_s", self.t0_s)?;
        require_finite_option("reference", self.reference)?;
        let band = match self.settling_band {
            SettlingBand::FractionOfPeak(f) | SettlingBand::Absolute(f) => f,
        };
        require_finite_option("settling_band", band)?;
        if band < 0.0 {
            return Err(invalid(
                "settling_band",
                format!("must be ≥ 0 (got {band})"),
            ));
        }
        let (low, high) = self.rise_time_limits;
        if !(low.is_finite() && high.is_finite() && 0.0 < low && low < high && high <= 1.0) {
            return Err(invalid(
                "rise_time_limits",
                format!("must satisfy 0 < low < high ≤ 1 (got ({low}, {high}))"),
            ));
        }
        require_finite_option("steady_state_window_s", self.steady_state_window_s)?;
        if self.steady_state_window_s <= 0.0 {
            return Err(invalid(
                "steady_state_window_s",
                format!("must be > 0 (got {})", self.steady_state_window_s),
            ));
        }
        Ok(())
    }
}

/// Metrics of a disturbance response (see the module doc for each definition).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResponseMetrics {
    /// Samples given.
    pub sample_count: usize,
    /// Samples at or after `t0`, the ones analysed.
    pub analysed_sample_count: usize,
    /// Largest deviation from the reference, signed.
    pub peak_deviation: f64,
    pub peak_time_s: f64,
    pub rise_time_s: Option<f64>,
    /// Half-width of the settling band actually used, in the signal's unit.
    pub settling_band: f64,
    pub settling_time_s: Option<f64>,
    pub steady_state_error: f64,
    pub upper_limit: f64,
    pub lower_limit: f64,
    pub overshoot_percent: f64,
    pub iae: f64,
    pub ise: f64,
    pub itae: f64,
    pub options: ResponseOptions,
}

/// Disturbance-response metrics of `(t, y)` about `options.reference`, from `options.t0_s`.
pub fn response_metrics(
    t: &[f64],
    y: &[f64],
    options: &ResponseOptions,
) -> Result<ResponseMetrics, MetricsError> {
    check_lengths(t, y)?;
    response_metrics_streamed(&mut Slices { t, y }, options)
}

/// Samples `(t, value)` in order that can be read through more than once: what the streaming
/// metrics take, so a series too long for memory can come from a file.
pub trait SampleSource {
    /// Calls `visit(t_s, value)` for every sample, in order. An error (e.g. a failed read) ends
    /// the metrics with [`MetricsError::Source`].
    fn replay(&mut self, visit: &mut dyn FnMut(f64, f64)) -> Result<(), String>;
}

/// Two slices of equal length as a [`SampleSource`].
pub struct Slices<'a> {
    pub t: &'a [f64],
    pub y: &'a [f64],
}

impl SampleSource for Slices<'_> {
    fn replay(&mut self, visit: &mut dyn FnMut(f64, f64)) -> Result<(), String> {
        for (&time, &value) in self.t.iter().zip(self.y) {
            visit(time, value);
        }
        Ok(())
    }
}

/// [`check_series`] as a stream: the first problem of each kind, reported in its order.
#[derive(Default)]
struct SeriesCheck {
    count: usize,
    previous_s: f64,
    non_finite_t: Option<(usize, f64)>,
    non_finite_value: Option<(usize, f64)>,
    not_increasing: Option<(usize, f64, f64)>,
}

impl SeriesCheck {
    fn visit(&mut self, time: f64, value: f64) {
        let index = self.count;
        if self.non_finite_t.is_none() && !time.is_finite() {
            self.non_finite_t = Some((index, time));
        }
        if self.non_finite_value.is_none() && !value.is_finite() {
            self.non_finite_value = Some((index, value));
        }
        if index > 0 && self.not_increasing.is_none() && time <= self.previous_s {
            self.not_increasing = Some((index, self.previous_s, time));
        }
        self.previous_s = time;
        self.count += 1;
    }

    fn result(&self, name: &'static str) -> Result<(), MetricsError> {
        if self.count == 0 {
            return Err(MetricsError::Empty);
        }
        if let Some((index, value)) = self.non_finite_t {
            return Err(MetricsError::NonFinite {
                series: "t",
                index,
                value,
            });
        }
        if let Some((index, value)) = self.non_finite_value {
            return Err(MetricsError::NonFinite {
                series: name,
                index,
                value,
            });
        }
        if let Some((index, previous_s, time_s)) = self.not_increasing {
            return Err(MetricsError::TimeNotIncreasing {
                index,
                previous_s,
                time_s,
            });
        }
        Ok(())
    }
}

/// A trapezoid sum `∫ f dt` built sample by sample, summed in the order (and from the `-0.0`)
/// of [`trapezoid`]'s `Iterator::sum`, so both give the same bits.
#[derive(Clone, Copy)]
struct Trapezoid {
    sum: f64,
}

impl Trapezoid {
    fn new() -> Self {
        Trapezoid { sum: -0.0 }
    }

    fn add(&mut self, f: f64, f_previous: f64, dt_s: f64) {
        self.sum += 0.5 * (f + f_previous) * dt_s;
    }
}

/// What the first pass of [`response_metrics_streamed`] finds.
struct ResponsePass1 {
    check: SeriesCheck,
    /// Leading samples before the onset (`partition_point` on sorted times).
    before_onset: usize,
    analysed: usize,
    last_time_s: f64,
    peak_index: usize,
    peak_deviation: f64,
    peak_time_s: f64,
    peak_magnitude_seen: f64,
    upper_limit: f64,
    lower_limit: f64,
    /// `fold(0, max)` of `−e` and of `e`: the overshoot for a positive and a negative peak.
    opposite_of_positive: f64,
    opposite_of_negative: f64,
    iae: Trapezoid,
    ise: Trapezoid,
    itae: Trapezoid,
    /// (t, |e|, e², (t − t0)·|e|) of the previous analysed sample.
    previous: Option<(f64, f64, f64, f64)>,
}

/// [`response_metrics`] of a [`SampleSource`], in two passes and bounded memory.
pub fn response_metrics_streamed(
    source: &mut dyn SampleSource,
    options: &ResponseOptions,
) -> Result<ResponseMetrics, MetricsError> {
    let t0_s = options.t0_s;
    let onset_s = t0_s - ONSET_TOLERANCE_S;
    let after_onset = |time: f64| (time - t0_s).max(0.0);
    let mut pass = ResponsePass1 {
        check: SeriesCheck::default(),
        before_onset: 0,
        analysed: 0,
        last_time_s: 0.0,
        peak_index: 0,
        peak_deviation: 0.0,
        peak_time_s: 0.0,
        peak_magnitude_seen: f64::NEG_INFINITY,
        upper_limit: f64::NEG_INFINITY,
        lower_limit: f64::INFINITY,
        opposite_of_positive: 0.0,
        opposite_of_negative: 0.0,
        iae: Trapezoid::new(),
        ise: Trapezoid::new(),
        itae: Trapezoid::new(),
        previous: None,
    };
    source
        .replay(&mut |time, value| {
            pass.check.visit(time, value);
            pass.last_time_s = time;
            if pass.analysed == 0 && time < onset_s {
                pass.before_onset += 1;
                return;
            }
            let e = value - options.reference;
            let magnitude = e.abs();
            if magnitude > pass.peak_magnitude_seen {
                pass.peak_magnitude_seen = magnitude;
                pass.peak_index = pass.analysed;
                pass.peak_deviation = e;
                pass.peak_time_s = time;
            }
            pass.upper_limit = pass.upper_limit.max(value);
            pass.lower_limit = pass.lower_limit.min(value);
            pass.opposite_of_positive = pass.opposite_of_positive.max(-e);
            pass.opposite_of_negative = pass.opposite_of_negative.max(e);
            let now = (time, magnitude, e * e, after_onset(time) * magnitude);
            if let Some((previous_s, abs_e, square_e, weighted_e)) = pass.previous {
                let dt_s = time - previous_s;
                pass.iae.add(now.1, abs_e, dt_s);
                pass.ise.add(now.2, square_e, dt_s);
                pass.itae.add(now.3, weighted_e, dt_s);
            }
            pass.previous = Some(now);
            pass.analysed += 1;
        })
        .map_err(MetricsError::Source)?;
    pass.check.result("y")?;
    options.check()?;
    if pass.analysed == 0 {
        return Err(MetricsError::NoSamplesAfterOnset {
            t0_s,
            last_time_s: pass.last_time_s,
        });
    }

    let peak_deviation = pass.peak_deviation;
    let peak_magnitude = peak_deviation.abs();
    let peak_side = if peak_deviation < 0.0 { -1.0 } else { 1.0 };
    let settling_band = match options.settling_band {
        SettlingBand::FractionOfPeak(fraction) => fraction * peak_magnitude,
        SettlingBand::Absolute(band) => band,
    };
    let (low, high) = options.rise_time_limits;
    let window_start_s = pass.last_time_s - options.steady_state_window_s;
    let mut index = 0;
    let mut last_outside: Option<(usize, f64)> = None;
    let mut reaching_low: Option<f64> = None;
    let mut reaching_high: Option<f64> = None;
    // (first time, first e, previous time, previous e, trapezoid of e) of the final window
    let mut window: Option<(f64, f64, f64, f64, Trapezoid)> = None;
    source
        .replay(&mut |time, value| {
            if index < pass.before_onset {
                index += 1;
                return;
            }
            let analysed = index - pass.before_onset;
            index += 1;
            let e = value - options.reference;
            if e.abs() > settling_band {
                last_outside = Some((analysed, time));
            }
            if reaching_low.is_none() && peak_side * e >= low * peak_magnitude {
                reaching_low = Some(time);
            }
            if reaching_high.is_none() && peak_side * e >= high * peak_magnitude {
                reaching_high = Some(time);
            }
            match &mut window {
                // every time is finite here (the first pass checked), so this is `partition_point`
                None if time >= window_start_s => {
                    window = Some((time, e, time, e, Trapezoid::new()));
                }
                None => {}
                Some((_, _, previous_s, previous_e, sum)) => {
                    sum.add(e, *previous_e, time - *previous_s);
                    *previous_s = time;
                    *previous_e = e;
                }
            }
        })
        .map_err(MetricsError::Source)?;
    let settling_time_s = match last_outside {
        None => Some(0.0),
        Some((k, _)) if k == pass.analysed - 1 => None,
        Some((_, time)) => Some(after_onset(time)),
    };
    let rise_time_s = last_outside
        .and(reaching_low.zip(reaching_high))
        .map(|(l, h)| h - l);
    // The last sample is always in its own window, so the window is never empty.
    let steady_state_error = match window {
        Some((first_s, first_e, last_s, _, sum)) => {
            let span_s = last_s - first_s;
            if span_s > 0.0 {
                sum.sum / span_s
            } else {
                first_e
            }
        }
        None => 0.0,
    };
    let overshoot_percent = if peak_magnitude > 0.0 {
        let opposite = if peak_side > 0.0 {
            pass.opposite_of_positive
        } else {
            pass.opposite_of_negative
        };
        100.0 * opposite / peak_magnitude
    } else {
        0.0
    };
    debug_assert!(pass.peak_index < pass.analysed);
    Ok(ResponseMetrics {
        sample_count: pass.check.count,
        analysed_sample_count: pass.analysed,
        peak_deviation,
        peak_time_s: after_onset(pass.peak_time_s),
        rise_time_s,
        settling_band,
        settling_time_s,
        steady_state_error,
        upper_limit: pass.upper_limit,
        lower_limit: pass.lower_limit,
        overshoot_percent,
        iae: pass.iae.sum,
        ise: pass.ise.sum,
        itae: pass.itae.sum,
        options: *options,
    })
}

/// Peak and saturation of a control voltage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct VoltageMetrics {
    pub sample_count: usize,
    pub peak_abs_voltage_v: f64,
    /// Sample time of the peak (not relative to an onset), s.
    pub peak_time_s: f64,
    pub limit_v: Option<f64>,
    pub saturated_sample_count: usize,
    pub saturated_time_s: f64,
}

/// Peak `|v|` and time spent at the limit `limit_v` (if any) of the voltage samples `(t, v)`.
pub fn voltage_metrics(
    t: &[f64],
    v: &[f64],
    limit_v: Option<f64>,
) -> Result<VoltageMetrics, MetricsError> {
    check_lengths(t, v)?;
    voltage_metrics_streamed(&mut Slices { t, y: v }, limit_v)
}

/// [`voltage_metrics`] of a [`SampleSource`], in one pass.
pub fn voltage_metrics_streamed(
    source: &mut dyn SampleSource,
    limit_v: Option<f64>,
) -> Result<VoltageMetrics, MetricsError> {
    let saturated =
        |v: f64| limit_v.is_some_and(|limit| v.abs() >= limit * (1.0 - SATURATION_MARGIN));
    let mut check = SeriesCheck::default();
    let mut peak: (f64, f64, f64) = (f64::NEG_INFINITY, 0.0, 0.0);
    let mut saturated_sample_count = 0;
    // Summed in Iterator::sum's order, from its -0.0.
    let mut saturated_time_s = -0.0;
    let mut previous: Option<(f64, bool)> = None;
    source
        .replay(&mut |time, v| {
            check.visit(time, v);
            if v.abs() > peak.0 {
                peak = (v.abs(), v, time);
            }
            let is_saturated = saturated(v);
            saturated_sample_count += usize::from(is_saturated);
            if let Some((previous_s, true)) = previous {
                saturated_time_s += time - previous_s;
            }
            previous = Some((time, is_saturated));
        })
        .map_err(MetricsError::Source)?;
    check.result("v")?;
    if let Some(limit) = limit_v
        && !(limit.is_finite() && limit > 0.0)
    {
        return Err(invalid(
            "limit_v",
            format!("must be a finite number > 0 (got {limit})"),
        ));
    }
    Ok(VoltageMetrics {
        sample_count: check.count,
        peak_abs_voltage_v: peak.1.abs(),
        peak_time_s: peak.2,
        limit_v,
        saturated_sample_count,
        saturated_time_s,
    })
}

fn check_lengths(t: &[f64], values: &[f64]) -> Result<(), MetricsError> {
    if t.len() == values.len() {
        Ok(())
    } else {
        Err(MetricsError::LengthMismatch {
            times: t.len(),
            values: values.len(),
        })
    }
}

fn check_series(t: &[f64], values: &[f64], name: &'static str) -> Result<(), MetricsError> {
    if t.len() != values.len() {
        return Err(MetricsError::LengthMismatch {
            times: t.len(),
            values: values.len(),
        });
    }
    if t.is_empty() {
        return Err(MetricsError::Empty);
    }
    for (series, samples) in [("t", t), (name, values)] {
        if let Some(index) = samples.iter().position(|v| !v.is_finite()) {
            return Err(MetricsError::NonFinite {
                series,
                index,
                value: samples[index],
            });
        }
    }
    if let Some(index) = (1..t.len()).find(|&i| t[i] <= t[i - 1]) {
        return Err(MetricsError::TimeNotIncreasing {
            index,
            previous_s: t[index - 1],
            time_s: t[index],
        });
    }
    Ok(())
}

fn invalid(option: &'static str, problem: String) -> MetricsError {
    MetricsError::InvalidOption { option, problem }
}

fn require_finite_option(option: &'static str, value: f64) -> Result<(), MetricsError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(invalid(
            option,
            format!("must be a finite number (got {value})"),
        ))
    }
}

/// numpy's `sign`: 0 for 0, where `f64::signum` would give ±1.
fn numpy_sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Index of the first largest item, as numpy's `argmax` (0 for an empty iterator).
fn first_argmax(values: impl Iterator<Item = f64>) -> usize {
    let mut best = (0, f64::NEG_INFINITY);
    for (i, v) in values.enumerate() {
        if v > best.1 {
            best = (i, v);
        }
    }
    best.0
}

/// Index of the first smallest item, as numpy's `argmin`.
fn first_argmin(values: impl Iterator<Item = f64>) -> usize {
    first_argmax(values.map(|v| -v))
}

/// The slice implementations the streamed ones replaced, kept as the reference they must match
/// bit for bit.
#[cfg(test)]
mod reference {
    use super::*;

    pub fn response_metrics(
        t: &[f64],
        y: &[f64],
        options: &ResponseOptions,
    ) -> Result<ResponseMetrics, MetricsError> {
        check_series(t, y, "y")?;
        options.check()?;
        let t0_s = options.t0_s;
        let first = t.partition_point(|&time| time < t0_s - ONSET_TOLERANCE_S);
        if first == t.len() {
            return Err(MetricsError::NoSamplesAfterOnset {
                t0_s,
                last_time_s: t[t.len() - 1],
            });
        }
        let (t, y) = (&t[first..], &y[first..]);
        let e: Vec<f64> = y.iter().map(|&v| v - options.reference).collect();
        let after_onset = |time: f64| (time - t0_s).max(0.0);

        let peak_index = first_argmax(e.iter().map(|v| v.abs()));
        let peak_deviation = e[peak_index];
        let peak_magnitude = peak_deviation.abs();
        let peak_side = if peak_deviation < 0.0 { -1.0 } else { 1.0 };

        let settling_band = match options.settling_band {
            SettlingBand::FractionOfPeak(fraction) => fraction * peak_magnitude,
            SettlingBand::Absolute(band) => band,
        };
        let last_outside = e.iter().rposition(|v| v.abs() > settling_band);
        let settling_time_s = match last_outside {
            None => Some(0.0),
            Some(k) if k == e.len() - 1 => None,
            Some(k) => Some(after_onset(t[k])),
        };

        let rise_time_s = last_outside.and_then(|_| {
            let (low, high) = options.rise_time_limits;
            let first_reaching = |fraction: f64| {
                e.iter()
                    .position(|&v| peak_side * v >= fraction * peak_magnitude)
            };
            first_reaching(low)
                .zip(first_reaching(high))
                .map(|(l, h)| t[h] - t[l])
        });

        let window_start_s = t[t.len() - 1] - options.steady_state_window_s;
        let window = t.partition_point(|&time| time < window_start_s);
        let steady_state_error = time_average(&t[window..], &e[window..]);

        let opposite = e.iter().map(|&v| -peak_side * v).fold(0.0, f64::max);
        let overshoot_percent = if peak_magnitude > 0.0 {
            100.0 * opposite / peak_magnitude
        } else {
            0.0
        };

        Ok(ResponseMetrics {
            sample_count: first + t.len(),
            analysed_sample_count: t.len(),
            peak_deviation,
            peak_time_s: after_onset(t[peak_index]),
            rise_time_s,
            settling_band,
            settling_time_s,
            steady_state_error,
            upper_limit: y.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            lower_limit: y.iter().copied().fold(f64::INFINITY, f64::min),
            overshoot_percent,
            iae: trapezoid(t, |i| e[i].abs()),
            ise: trapezoid(t, |i| e[i] * e[i]),
            itae: trapezoid(t, |i| after_onset(t[i]) * e[i].abs()),
            options: *options,
        })
    }

    pub fn voltage_metrics(
        t: &[f64],
        v: &[f64],
        limit_v: Option<f64>,
    ) -> Result<VoltageMetrics, MetricsError> {
        check_series(t, v, "v")?;
        if let Some(limit) = limit_v
            && !(limit.is_finite() && limit > 0.0)
        {
            return Err(invalid(
                "limit_v",
                format!("must be a finite number > 0 (got {limit})"),
            ));
        }
        let peak_index = first_argmax(v.iter().map(|x| x.abs()));
        let saturated =
            |i: usize| limit_v.is_some_and(|limit| v[i].abs() >= limit * (1.0 - SATURATION_MARGIN));
        let saturated_sample_count = (0..v.len()).filter(|&i| saturated(i)).count();
        let saturated_time_s = (0..v.len() - 1)
            .filter(|&i| saturated(i))
            .map(|i| t[i + 1] - t[i])
            .sum();
        Ok(VoltageMetrics {
            sample_count: v.len(),
            peak_abs_voltage_v: v[peak_index].abs(),
            peak_time_s: t[peak_index],
            limit_v,
            saturated_sample_count,
            saturated_time_s,
        })
    }

    /// `∫ f dt` by trapezoids over the sample times `t`, `f(i)` the integrand at sample `i`.
    fn trapezoid(t: &[f64], f: impl Fn(usize) -> f64) -> f64 {
        (1..t.len())
            .map(|i| 0.5 * (f(i) + f(i - 1)) * (t[i] - t[i - 1]))
            .sum()
    }

    /// Trapezoid time average of `e` over `t`; the single value when there is one sample.
    fn time_average(t: &[f64], e: &[f64]) -> f64 {
        let span_s = t[t.len() - 1] - t[0];
        if span_s > 0.0 {
            trapezoid(t, |i| e[i]) / span_s
        } else {
            e[0]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn bits(m: &ResponseMetrics) -> Vec<Option<u64>> {
        [
            Some(m.peak_deviation),
            Some(m.peak_time_s),
            m.rise_time_s,
            Some(m.settling_band),
            m.settling_time_s,
            Some(m.steady_state_error),
            Some(m.upper_limit),
            Some(m.lower_limit),
            Some(m.overshoot_percent),
            Some(m.iae),
            Some(m.ise),
            Some(m.itae),
        ]
        .iter()
        .map(|v| v.map(f64::to_bits))
        .chain([
            Some(m.sample_count as u64),
            Some(m.analysed_sample_count as u64),
        ])
        .collect()
    }

    /// Sample times from positive steps (some zero, to exercise the not-increasing error),
    /// values from a range that includes exact zeros and repeats.
    fn series() -> impl Strategy<Value = (Vec<f64>, Vec<f64>)> {
        proptest::collection::vec(
            (
                prop_oneof![1 => Just(0.0), 100 => Just(0.001), 300 => 0.0001..0.3f64],
                prop_oneof![
                    2 => Just(0.0),
                    2 => Just(-0.0),
                    2 => Just(0.5),
                    1 => Just(f64::INFINITY),
                    400 => -2.0..2.0f64
                ],
            ),
            0..200,
        )
        .prop_map(|steps| {
            let mut time = -0.2;
            steps
                .into_iter()
                .map(|(dt, value)| {
                    time += dt;
                    (time, value)
                })
                .unzip()
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn streamed_response_metrics_equal_the_slice_reference_bit_for_bit(
            (t, y) in series(),
            t0_s in prop_oneof![Just(0.0), -0.5..2.0f64],
            absolute in proptest::option::of(0.0..0.5f64),
            window_s in prop_oneof![Just(0.5), 0.001..3.0f64],
            reference in prop_oneof![Just(0.0), -0.5..0.5f64],
        ) {
            let options = ResponseOptions {
                t0_s,
                reference,
                settling_band: absolute.map_or(SettlingBand::default(), SettlingBand::Absolute),
                steady_state_window_s: window_s,
                ..ResponseOptions::default()
            };
            let streamed = response_metrics(&t, &y, &options);
            let sliced = reference::response_metrics(&t, &y, &options);
            match (&streamed, &sliced) {
                (Ok(a), Ok(b)) => prop_assert_eq!(bits(a), bits(b)),
                _ => prop_assert_eq!(streamed, sliced),
            }
        }

        #[test]
        fn streamed_voltage_metrics_equal_the_slice_reference_bit_for_bit(
            (t, v) in series(),
            limit in proptest::option::of(prop_oneof![Just(0.5), Just(-1.0), 0.1..2.0f64]),
        ) {
            let streamed = voltage_metrics(&t, &v, limit);
            let sliced = reference::voltage_metrics(&t, &v, limit);
            match (&streamed, &sliced) {
                (Ok(a), Ok(b)) => {
                    prop_assert_eq!(a.peak_abs_voltage_v.to_bits(), b.peak_abs_voltage_v.to_bits());
                    prop_assert_eq!(a.peak_time_s.to_bits(), b.peak_time_s.to_bits());
                    prop_assert_eq!(a.saturated_time_s.to_bits(), b.saturated_time_s.to_bits());
                    prop_assert_eq!(a.saturated_sample_count, b.saturated_sample_count);
                    prop_assert_eq!(a.sample_count, b.sample_count);
                }
                _ => prop_assert_eq!(streamed, sliced),
            }
        }
    }
}
