//! Mamdani fuzzy tilt controller (paper §3.4, Table 2, Fig. 7–9 and 13): two inputs, one output, everything configurable.
//!
//! # Signals and input scaling
//! With `θ_ref` from the optional outer position loop ([`PositionLoopConfig`], `θ_ref = 0` when
//! it is off) and the position reference at `x = 0`:
//!
//! - error `e = θ_ref − θ` (rad), normalised `ê = clip(error_scale_per_rad · e, −1, 1)`;
//! - d(error) `ė = −θ̇` (rad/s), normalised `d̂ = clip(error_rate_scale_per_rad_s · ė, −1, 1)`.
//!   The rate of `θ_ref` is left out: it would need `ẍ`, which the state does not carry, and
//!   the outer loop is slow next to the tilt dynamics.
//! - The fuzzy system maps `(ê, d̂)` to `û ∈ [−1, 1]`; the voltage is
//!   `saturate(output_scale_v · û, voltage_limit_v)`.
//!
//! A non-finite normalised input (NaN from an overflowing state) is treated as 0, so that the
//! output is always a finite voltage.
//!
//! Sign: a stabilising tilt law has the shape `V ≈ −(kp·θ + kd·θ̇) = kp·e + kd·ė` (see
//! `plant_sim::conventions`), so a `pos` error and a `pos` d(error) must ask for a `pos` output.
//!
//! # Inference
//! AND = min, implication = min (clipping the output set), aggregation = max, defuzzification =
//! the exact centroid of the piecewise-linear aggregate ([`membership::clipped_centroid`]).
//! When no rule fires (the sets leave a gap), `û = 0`. With `inference: table` (the default),
//! the exact surface is precomputed on a `table_size × table_size` grid over `[−1, 1]²` and
//! bilinearly interpolated at run time (≈ 27 ns per update against ≈ 370 ns for exact
//! inference, release build; |lookup − exact| < 3·10⁻³ of full scale at 201 × 201, checked by
//! a test); `inference: exact` runs the full inference each period.
//!
//! # Parameters (`controller.flc`, ROS 2 parameter YAML; every key optional, defaults = [`FlcConfig::paper_default`])
//! ```yaml
//! flc:
//!   error_scale_per_rad: 5.0            # ê per rad of error
//!   error_rate_scale_per_rad_s: 0.5     # d̂ per rad/s of d(error)
//!   output_scale_v: 12.0                # volts at û = 1
//!   error:                              # sets of ê, in order (the rule table's columns)
//!     sets: [neg, zero, pos]
//!     points:                           # 3 points = triangle [a, peak, d]; 4 = trapezoid [a, b, c, d]
//!       neg: [-1.0, -1.0, -0.5, 0.0]
//!       zero: [-0.5, 0.0, 0.5]
//!       pos: [0.0, 0.5, 1.0, 1.0]
//!   d_error: {sets: [...], points: {...}}   # sets of d̂ (the rule table's rows), same shape
//!   output: {sets: [...], points: {...}}    # sets of û, same shape
//!   rules: table2                       # table2 | symmetric | custom
//!   rule_table:                         # only with `rules: custom`: one row per d_error set,
//!     neg: [neg, neg, zero]             #   each listing the output set for every error set
//!     zero: [neg, zero, pos]
//!     pos: [zero, pos, pos]
//!   inference: table                    # table | exact
//!   table_size: 201                     # grid points per axis of the lookup surface (2..=2001)
//!   position_loop: {kp_rad_per_m: 0.0, kd_rad_s_per_m: 0.0, max_tilt_reference_rad: 0.0}
//! ```
//! An `error`, `d_error` or `output` block, when given, needs both `sets` and `points` (a
//! partial block does not merge with the default sets; parameter files merge key by key, so an
//! override of one set's points on top of a complete block works).
//! Set names are ROS-name-like (`[A-Za-z0-9_]`, starting with a letter) and unique per input;
//! points lie in `[−1, 1]`, are non-decreasing and span a positive width.
//!
//! # Rule presets
//! - `table2` — the paper's Table 2, rows d(error) Neg/Zero/Pos, columns error Neg/Zero/Pos:
//!   `[[Small, Small, High], [Small, Mid, High], [High, High, High]]`, where Table 2's output
//!   words map onto the text's output sets by position: Small → 1st output set (`neg`), Mid →
//!   2nd (`zero`), High → 3rd (`pos`). The text says d(error) has two sets (Decrease, Increase)
//!   while Table 2 has three rows; three is the default. With two d_error sets configured,
//!   `table2` uses Table 2's Neg row for the first (Decrease) and its Pos row for the second
//!   (Increase). Table 2 is not odd-symmetric: it asks for `pos` in 5 of 9 cells.
//! - `symmetric` — a PD-like table for any set counts: the output index is the rounded mean of
//!   the two inputs' (normalised) set indices, which for 3×3×3 gives
//!   `[[neg, neg, zero], [neg, zero, pos], [zero, pos, pos]]` (zero on the anti-diagonal).
//! - `custom` — `rule_table` as above.

pub mod membership;
pub mod surface;

pub use membership::Trapezoid;
pub use surface::RuleSurface;

use crate::position_loop::PositionLoopConfig;
use crate::registry::{BuildContext, ControllerSpec};
use crate::{ControlOutput, Controller, Diagnostics};
use membership::{CentroidScratch, clipped_centroid};
use params::{ParamError, Validate};
use plant_sim::State;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

/// Largest lookup-surface grid per axis (2001² values = 32 MB).
pub const MAX_TABLE_SIZE: usize = 2001;

/// The named fuzzy sets of one variable on the normalised universe `[−1, 1]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FuzzySets {
    /// Set names in order (the order of the rule table's rows or columns).
    pub sets: Vec<String>,
    /// Points of each set: 3 = triangle `[a, peak, d]`, 4 = trapezoid `[a, b, c, d]`.
    pub points: BTreeMap<String, Vec<f64>>,
}

impl FuzzySets {
    /// Builds sets from `(name, points)` pairs, in order.
    pub fn new(sets: &[(&str, &[f64])]) -> FuzzySets {
        FuzzySets {
            sets: sets.iter().map(|(n, _)| n.to_string()).collect(),
            points: sets
                .iter()
                .map(|(n, p)| (n.to_string(), p.to_vec()))
                .collect(),
        }
    }

    /// `neg` = trapezoid `[−1, −1, −0.5, 0]`, `zero` = triangle `[−0.5, 0, 0.5]`, `pos` =
    /// trapezoid `[0, 0.5, 1, 1]`: our reading of Fig. 7–9 (symmetric, shoulders at the edges).
    pub fn neg_zero_pos() -> FuzzySets {
        FuzzySets::new(&[
            ("neg", &[-1.0, -1.0, -0.5, 0.0]),
            ("zero", &[-0.5, 0.0, 0.5]),
            ("pos", &[0.0, 0.5, 1.0, 1.0]),
        ])
    }

    /// Five output levels for the symmetric table (`nb`, `ns`, `z`, `ps`, `pb`): triangles
    /// peaking at −1, −0.5, 0, 0.5, 1 (shoulders at the edges). With three error and three
    /// d(error) sets the symmetric preset then gives every anti-diagonal its own output set,
    /// which makes the surface monotone (three output sets merge cells and it dips slightly).
    pub fn five_levels() -> FuzzySets {
        FuzzySets::new(&[
            ("nb", &[-1.0, -1.0, -0.5]),
            ("ns", &[-1.0, -0.5, 0.0]),
            ("z", &[-0.5, 0.0, 0.5]),
            ("ps", &[0.0, 0.5, 1.0]),
            ("pb", &[0.5, 1.0, 1.0]),
        ])
    }

    /// The text's two d(error) sets: `decrease` = `[−1, −1, 1]`, `increase` = `[−1, 1, 1]`.
    pub fn decrease_increase() -> FuzzySets {
        FuzzySets::new(&[
            ("decrease", &[-1.0, -1.0, 1.0]),
            ("increase", &[-1.0, 1.0, 1.0]),
        ])
    }

    fn resolve(&self) -> Vec<Trapezoid> {
        self.sets
            .iter()
            .filter_map(|n| self.points.get(n).and_then(|p| Trapezoid::from_points(p)))
            .collect()
    }

    fn index_of(&self, name: &str) -> Option<usize> {
        self.sets.iter().position(|s| s == name)
    }
}

impl Default for FuzzySets {
    fn default() -> Self {
        FuzzySets::neg_zero_pos()
    }
}

impl Validate for FuzzySets {
    fn validate(&self) -> Result<(), ParamError> {
        if self.sets.is_empty() {
            return Err(ParamError::new("sets", "needs at least one set name"));
        }
        for (i, name) in self.sets.iter().enumerate() {
            let well_formed = name.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
                && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
            if !well_formed {
                return Err(ParamError::new(
                    format!("sets[{i}]"),
                    format!(
                        "set name '{name}' must start with a letter and hold only letters, digits and '_'"
                    ),
                ));
            }
            if self.sets[..i].contains(name) {
                return Err(ParamError::new(
                    format!("sets[{i}]"),
                    format!("set name '{name}' appears twice"),
                ));
            }
            let key = format!("points.{name}");
            let Some(points) = self.points.get(name) else {
                return Err(ParamError::new(
                    key,
                    "missing (every set in `sets` needs its points)",
                ));
            };
            validate_points(&key, points)?;
        }
        if let Some(extra) = self.points.keys().find(|k| !self.sets.contains(k)) {
            return Err(ParamError::new(
                format!("points.{extra}"),
                format!(
                    "no set named '{extra}' in `sets` ({})",
                    self.sets.join(", ")
                ),
            ));
        }
        Ok(())
    }
}

fn validate_points(key: &str, points: &[f64]) -> Result<(), ParamError> {
    if !(3..=4).contains(&points.len()) {
        return Err(ParamError::new(
            key,
            format!(
                "needs 3 points (triangle) or 4 points (trapezoid), got {}",
                points.len()
            ),
        ));
    }
    for &p in points {
        params::require_in_range(key, p, -1.0, 1.0)?;
    }
    if points.windows(2).any(|w| w[1] < w[0]) {
        return Err(ParamError::new(
            key,
            format!("points must be non-decreasing (got {points:?})"),
        ));
    }
    if points[points.len() - 1] <= points[0] {
        return Err(ParamError::new(
            key,
            format!("set has zero width (got {points:?})"),
        ));
    }
    Ok(())
}

/// Which rule table the controller uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RulePreset {
    /// The paper's Table 2 (see the module documentation for the mapping).
    #[default]
    Table2,
    /// Odd-symmetric PD-like table (zero on the anti-diagonal).
    Symmetric,
    /// The explicit `rule_table`.
    Custom,
}

/// How the output is computed at run time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Inference {
    /// Full Mamdani inference with the exact centroid each period.
    Exact,
    /// Bilinear interpolation of the exact surface precomputed on a grid.
    #[default]
    Table,
}

/// Every parameter of the fuzzy controller (the `flc` section of the controller node).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlcConfig {
    /// Normalised error per radian of tilt error, 1/rad.
    pub error_scale_per_rad: f64,
    /// Normalised d(error) per rad/s, s/rad.
    pub error_rate_scale_per_rad_s: f64,
    /// Voltage at normalised output 1, V.
    pub output_scale_v: f64,
    /// Sets of the error (rule-table columns).
    pub error: FuzzySets,
    /// Sets of d(error) (rule-table rows).
    pub d_error: FuzzySets,
    /// Sets of the output.
    pub output: FuzzySets,
    /// Rule table preset.
    pub rules: RulePreset,
    /// With `rules: custom`: d_error set name → output set name for each error set, in order.
    pub rule_table: BTreeMap<String, Vec<String>>,
    /// Exact inference or interpolated lookup surface.
    pub inference: Inference,
    /// Grid points per axis of the lookup surface.
    pub table_size: usize,
    /// Optional outer position loop producing `θ_ref`.
    pub position_loop: PositionLoopConfig,
}

impl Default for FlcConfig {
    fn default() -> Self {
        FlcConfig::paper_default()
    }
}

impl FlcConfig {
    /// The paper's controller as far as the text defines it: Table 2 rules, three symmetric
    /// neg/zero/pos sets per variable ([`FuzzySets::neg_zero_pos`]). The scales are not in the
    /// paper; these ones make `|e| = 0.2 rad` and `|ė| = 2 rad/s` span the universe and give
    /// 12 V at `û = 1`.
    pub fn paper_default() -> FlcConfig {
        FlcConfig {
            error_scale_per_rad: 5.0,
            error_rate_scale_per_rad_s: 0.5,
            output_scale_v: 12.0,
            error: FuzzySets::neg_zero_pos(),
            d_error: FuzzySets::neg_zero_pos(),
            output: FuzzySets::neg_zero_pos(),
            rules: RulePreset::Table2,
            rule_table: BTreeMap::new(),
            inference: Inference::Table,
            table_size: 201,
            position_loop: PositionLoopConfig::default(),
        }
    }

    /// [`FlcConfig::paper_default`] with the odd-symmetric PD-like rule table and the given scales.
    pub fn symmetric(
        error_scale_per_rad: f64,
        error_rate_scale_per_rad_s: f64,
        output_scale_v: f64,
    ) -> FlcConfig {
        FlcConfig {
            error_scale_per_rad,
            error_rate_scale_per_rad_s,
            output_scale_v,
            rules: RulePreset::Symmetric,
            ..FlcConfig::paper_default()
        }
    }

    /// The rule table as output-set indices, row-major (row = d_error set, column = error set).
    /// Errors name the key relative to the `flc` section. Assumes the sets are valid.
    fn rule_indices(&self) -> Result<Vec<usize>, ParamError> {
        let (ne, nd, no) = (
            self.error.sets.len(),
            self.d_error.sets.len(),
            self.output.sets.len(),
        );
        if self.rules != RulePreset::Custom && !self.rule_table.is_empty() {
            return Err(ParamError::new(
                "rule_table",
                "is only read with `rules: custom`; remove it or set `rules: custom`",
            ));
        }
        match self.rules {
            RulePreset::Table2 => {
                const TABLE2: [[usize; 3]; 3] = [[0, 0, 2], [0, 1, 2], [2, 2, 2]];
                if ne != 3 || no != 3 || !(nd == 2 || nd == 3) {
                    return Err(ParamError::new(
                        "rules",
                        format!(
                            "table2 needs 3 error sets, 2 or 3 d_error sets and 3 output sets \
                             (got {ne}, {nd}, {no}); use `rules: custom` for other shapes"
                        ),
                    ));
                }
                let rows: &[usize] = if nd == 3 { &[0, 1, 2] } else { &[0, 2] };
                Ok(rows.iter().flat_map(|&r| TABLE2[r]).collect())
            }
            RulePreset::Symmetric => {
                if ne < 2 || nd < 2 || no < 2 {
                    return Err(ParamError::new(
                        "rules",
                        format!(
                            "symmetric needs at least 2 sets per variable (got {ne}, {nd}, {no})"
                        ),
                    ));
                }
                let top = (no - 1) as f64;
                let mut table = Vec::with_capacity(nd * ne);
                for j in 0..nd {
                    for i in 0..ne {
                        let mean = 0.5 * (i as f64 / (ne - 1) as f64 + j as f64 / (nd - 1) as f64);
                        // centred rounding (half away from zero) keeps the table odd-symmetric
                        let centred = (mean * top - 0.5 * top).round();
                        table.push((centred + 0.5 * top).round().clamp(0.0, top) as usize);
                    }
                }
                Ok(table)
            }
            RulePreset::Custom => {
                let mut table = Vec::with_capacity(nd * ne);
                for row in &self.d_error.sets {
                    let key = format!("rule_table.{row}");
                    let Some(outputs) = self.rule_table.get(row) else {
                        return Err(ParamError::new(
                            key,
                            format!(
                                "missing: needs one output set per error set ({})",
                                self.error.sets.join(", ")
                            ),
                        ));
                    };
                    if outputs.len() != ne {
                        return Err(ParamError::new(
                            key,
                            format!(
                                "has {} entries; needs {ne}, one per error set ({})",
                                outputs.len(),
                                self.error.sets.join(", ")
                            ),
                        ));
                    }
                    for (i, name) in outputs.iter().enumerate() {
                        let Some(k) = self.output.index_of(name) else {
                            return Err(ParamError::new(
                                format!("{key}[{i}]"),
                                format!(
                                    "unknown output set '{name}'; allowed: {}",
                                    self.output.sets.join(", ")
                                ),
                            ));
                        };
                        table.push(k);
                    }
                }
                if let Some(extra) = self
                    .rule_table
                    .keys()
                    .find(|k| self.d_error.index_of(k).is_none())
                {
                    return Err(ParamError::new(
                        format!("rule_table.{extra}"),
                        format!(
                            "no d_error set named '{extra}' ({})",
                            self.d_error.sets.join(", ")
                        ),
                    ));
                }
                Ok(table)
            }
        }
    }
}

impl Validate for FlcConfig {
    fn validate(&self) -> Result<(), ParamError> {
        params::require_positive("error_scale_per_rad", self.error_scale_per_rad)?;
        params::require_positive(
            "error_rate_scale_per_rad_s",
            self.error_rate_scale_per_rad_s,
        )?;
        params::require_positive("output_scale_v", self.output_scale_v)?;
        self.error.validate().map_err(|e| e.within("error"))?;
        self.d_error.validate().map_err(|e| e.within("d_error"))?;
        self.output.validate().map_err(|e| e.within("output"))?;
        self.rule_indices()?;
        if !(2..=MAX_TABLE_SIZE).contains(&self.table_size) {
            return Err(ParamError::new(
                "table_size",
                format!(
                    "must be within [2, {MAX_TABLE_SIZE}] (got {})",
                    self.table_size
                ),
            ));
        }
        self.position_loop
            .validate()
            .map_err(|e| e.within("position_loop"))
    }
}

/// The fuzzy system on the normalised universe: sets and rules, no scaling.
#[derive(Clone, Debug)]
struct FuzzySystem {
    error: Vec<Trapezoid>,
    d_error: Vec<Trapezoid>,
    output: Vec<Trapezoid>,
    /// Output-set index per rule, row-major (row = d_error set).
    rules: Vec<usize>,
}

/// Buffers for exact inference.
#[derive(Clone, Debug, Default)]
struct Scratch {
    mu_error: Vec<f64>,
    mu_d_error: Vec<f64>,
    levels: Vec<f64>,
    centroid: CentroidScratch,
}

impl FuzzySystem {
    fn firing_strengths(&self, e: f64, de: f64) -> Vec<f64> {
        let mut w = Vec::with_capacity(self.rules.len());
        for d in &self.d_error {
            let md = d.degree(de);
            for s in &self.error {
                w.push(md.min(s.degree(e)));
            }
        }
        w
    }

    fn evaluate(&self, e: f64, de: f64, scratch: &mut Scratch) -> f64 {
        let Scratch {
            mu_error,
            mu_d_error,
            levels,
            centroid,
        } = scratch;
        mu_error.clear();
        mu_error.extend(self.error.iter().map(|s| s.degree(e)));
        mu_d_error.clear();
        mu_d_error.extend(self.d_error.iter().map(|s| s.degree(de)));
        levels.clear();
        levels.resize(self.output.len(), 0.0);
        let ne = mu_error.len();
        for (j, &md) in mu_d_error.iter().enumerate() {
            if md <= 0.0 {
                continue;
            }
            for (i, &me) in mu_error.iter().enumerate() {
                let k = self.rules[j * ne + i];
                // max of clips of one set = clip at the largest level
                levels[k] = levels[k].max(md.min(me));
            }
        }
        clipped_centroid(&self.output, levels, centroid).unwrap_or(0.0)
    }
}

/// The exact surface sampled on a uniform grid over `[−1, 1]²`, bilinearly interpolated.
#[derive(Clone, Debug)]
struct LookupSurface {
    size: usize,
    cells_per_unit: f64,
    /// Row-major, row = d̂ index; shared by every controller with the same sets and rules.
    values: Arc<[f64]>,
}

/// What a lookup surface depends on: the sets and rules on the normalised universe (not the
/// scalings, which act outside it), and the grid.
#[derive(Clone, Debug, PartialEq)]
struct SurfaceKey {
    error: Vec<Trapezoid>,
    d_error: Vec<Trapezoid>,
    output: Vec<Trapezoid>,
    rules: Vec<usize>,
    size: usize,
}

/// The surfaces built last: building one costs ~15 ms at 201 × 201, and a tuner or a batch
/// builds many controllers that differ in their scalings only.
static SURFACES: Mutex<Vec<(SurfaceKey, Arc<[f64]>)>> = Mutex::new(Vec::new());

/// Surfaces kept in [`SURFACES`].
const CACHED_SURFACES: usize = 4;

impl LookupSurface {
    /// The surface of `system`, from the cache when the same sets and rules were built lately
    /// (the same values bit for bit: the build is deterministic).
    fn new(system: &FuzzySystem, size: usize) -> LookupSurface {
        let key = SurfaceKey {
            error: system.error.clone(),
            d_error: system.d_error.clone(),
            output: system.output.clone(),
            rules: system.rules.clone(),
            size,
        };
        let cached = {
            let cache = SURFACES.lock().unwrap_or_else(|p| p.into_inner());
            cache
                .iter()
                .find(|(k, _)| *k == key)
                .map(|(_, v)| Arc::clone(v))
        };
        let values = cached.unwrap_or_else(|| {
            let values: Arc<[f64]> = Self::build(system, size).into();
            let mut cache = SURFACES.lock().unwrap_or_else(|p| p.into_inner());
            if cache.len() >= CACHED_SURFACES {
                cache.remove(0);
            }
            cache.push((key, Arc::clone(&values)));
            values
        });
        LookupSurface {
            size,
            cells_per_unit: (size - 1) as f64 / 2.0,
            values,
        }
    }

    fn build(system: &FuzzySystem, size: usize) -> Vec<f64> {
        let mut scratch = Scratch::default();
        let step = 2.0 / (size - 1) as f64;
        let grid = |k: usize| {
            if k + 1 == size {
                1.0
            } else {
                -1.0 + k as f64 * step
            }
        };
        let mut values = Vec::with_capacity(size * size);
        for j in 0..size {
            for i in 0..size {
                values.push(system.evaluate(grid(i), grid(j), &mut scratch));
            }
        }
        values
    }

    #[inline]
    fn evaluate(&self, e: f64, de: f64) -> f64 {
        let last = (self.size - 2) as f64;
        let fx = (e + 1.0) * self.cells_per_unit;
        let fy = (de + 1.0) * self.cells_per_unit;
        let cx = fx.floor().clamp(0.0, last);
        let cy = fy.floor().clamp(0.0, last);
        let (tx, ty) = (fx - cx, fy - cy);
        let i = cy as usize * self.size + cx as usize;
        let v = &self.values;
        let (v00, v01) = (v[i], v[i + 1]);
        let (v10, v11) = (v[i + self.size], v[i + self.size + 1]);
        let bottom = v00 + (v01 - v00) * tx;
        let top = v10 + (v11 - v10) * tx;
        bottom + (top - bottom) * ty
    }
}

/// Normalises one input: scale, clip to `[−1, 1]`, NaN → 0.
#[inline]
fn normalise(value: f64, scale: f64) -> f64 {
    let x = value * scale;
    if x.is_nan() { 0.0 } else { x.clamp(-1.0, 1.0) }
}

/// The fuzzy tilt controller.
#[derive(Clone, Debug)]
pub struct Flc {
    error_scale_per_rad: f64,
    error_rate_scale_per_rad_s: f64,
    output_scale_v: f64,
    voltage_limit_v: f64,
    position_loop: PositionLoopConfig,
    inference: Inference,
    system: FuzzySystem,
    table: Option<LookupSurface>,
    scratch: Scratch,
    /// Normalised inputs of the last update, for diagnostics.
    last_inputs: Option<(f64, f64)>,
    last_tilt_reference_rad: f64,
}

impl ControllerSpec for FlcConfig {
    const NAME: &'static str = "flc";
    const TITLE: &'static str = "FLC";
    const SUMMARY: &'static str = "fuzzy controller: error and d(error) sets, a rule table (the paper's Table 2 or a symmetric one), centroid defuzzification";

    fn build(&self, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>, ParamError> {
        Ok(Box::new(Flc::new(self, ctx.voltage_limit_v)?))
    }
}

impl Flc {
    /// Validates `config` and builds the controller (precomputing the lookup surface when
    /// `inference: table`). `voltage_limit_v` is the controller node's output limit (0 = none).
    pub fn new(config: &FlcConfig, voltage_limit_v: f64) -> Result<Flc, ParamError> {
        config.validate()?;
        params::require_non_negative("voltage_limit_v", voltage_limit_v)?;
        let system = FuzzySystem {
            error: config.error.resolve(),
            d_error: config.d_error.resolve(),
            output: config.output.resolve(),
            rules: config.rule_indices()?,
        };
        let table = match config.inference {
            Inference::Table => Some(LookupSurface::new(&system, config.table_size)),
            Inference::Exact => None,
        };
        Ok(Flc {
            error_scale_per_rad: config.error_scale_per_rad,
            error_rate_scale_per_rad_s: config.error_rate_scale_per_rad_s,
            output_scale_v: config.output_scale_v,
            voltage_limit_v,
            position_loop: config.position_loop,
            inference: config.inference,
            system,
            table,
            scratch: Scratch::default(),
            last_inputs: None,
            last_tilt_reference_rad: 0.0,
        })
    }

    /// The inference mode in use.
    pub fn inference(&self) -> Inference {
        self.inference
    }

    /// Normalised output `û ∈ [−1, 1]` for normalised inputs (clipped to `[−1, 1]`; NaN → 0),
    /// by the configured inference.
    pub fn output_normalised(&mut self, error: f64, d_error: f64) -> f64 {
        let (e, de) = (normalise(error, 1.0), normalise(d_error, 1.0));
        match &self.table {
            Some(table) => table.evaluate(e, de),
            None => self.system.evaluate(e, de, &mut self.scratch),
        }
    }

    /// Normalised output by exact inference, whatever the configured mode.
    pub fn output_normalised_exact(&self, error: f64, d_error: f64) -> f64 {
        let (e, de) = (normalise(error, 1.0), normalise(d_error, 1.0));
        self.system.evaluate(e, de, &mut Scratch::default())
    }

    /// Rule firing strengths for normalised inputs, row-major (row = d_error set).
    pub fn firing_strengths(&self, error: f64, d_error: f64) -> Vec<f64> {
        self.system
            .firing_strengths(normalise(error, 1.0), normalise(d_error, 1.0))
    }

    /// Commanded voltage for a physical error (rad) and d(error) (rad/s):
    /// `saturate(output_scale_v · û, voltage_limit_v)`.
    pub fn output_for(&mut self, error_rad: f64, error_rate_rad_s: f64) -> ControlOutput {
        let e = normalise(error_rad, self.error_scale_per_rad);
        let de = normalise(error_rate_rad_s, self.error_rate_scale_per_rad_s);
        self.last_inputs = Some((e, de));
        let u = match &self.table {
            Some(table) => table.evaluate(e, de),
            None => self.system.evaluate(e, de, &mut self.scratch),
        };
        crate::saturate(self.output_scale_v * u, self.voltage_limit_v)
    }

    /// The output over an `n × n` grid spanning the normalised universe, in physical units
    /// (error ±1/error_scale rad, d(error) ±1/error_rate_scale rad/s, saturated volts), by the
    /// configured inference. `n` below 2 is taken as 2.
    pub fn rule_surface(&self, n: usize) -> RuleSurface {
        let n = n.max(2);
        let grid = |k: usize| -1.0 + 2.0 * k as f64 / (n - 1) as f64;
        let mut scratch = Scratch::default();
        let mut output_v = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                let u = match &self.table {
                    Some(table) => table.evaluate(grid(i), grid(j)),
                    None => self.system.evaluate(grid(i), grid(j), &mut scratch),
                };
                output_v
                    .push(crate::saturate(self.output_scale_v * u, self.voltage_limit_v).voltage_v);
            }
        }
        RuleSurface {
            errors_rad: (0..n).map(|i| grid(i) / self.error_scale_per_rad).collect(),
            error_rates_rad_s: (0..n)
                .map(|j| grid(j) / self.error_rate_scale_per_rad_s)
                .collect(),
            output_v,
        }
    }
}

impl Controller for Flc {
    fn name(&self) -> &'static str {
        "flc"
    }

    fn update(&mut self, state: &State, _period_s: f64) -> ControlOutput {
        let tilt_reference_rad = self
            .position_loop
            .tilt_reference_for(state, 0.0)
            .unwrap_or(0.0);
        self.last_tilt_reference_rad = tilt_reference_rad;
        self.output_for(tilt_reference_rad - state.tilt_rad, -state.tilt_rate_rad_s)
    }

    fn reset(&mut self) {
        self.last_inputs = None;
        self.last_tilt_reference_rad = 0.0;
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics {
            fuzzy_activations: self
                .last_inputs
                .map(|(e, de)| self.system.firing_strengths(e, de)),
            tilt_reference_rad: self
                .position_loop
                .is_enabled()
                .then_some(self.last_tilt_reference_rad),
            ..Diagnostics::default()
        }
    }
}
