//! Triangular/trapezoidal membership functions and the exact centroid of a clipped aggregate.

/// A trapezoidal membership function `[a, b, c, d]`: 0 outside `(a, d)`, rising linearly on
/// `[a, b]`, 1 on `[b, c]`, falling on `[c, d]`. A triangle has `b == c`; a shoulder at the
/// edge of the universe has `a == b` (or `c == d`), which makes that edge a vertical step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trapezoid {
    pub a: f64,
    pub b: f64,
    pub c: f64,
    pub d: f64,
}

impl Trapezoid {
    /// From 3 points (triangle `[a, peak, d]`) or 4 points (trapezoid); `None` for other lengths.
    /// Ordering is checked by the configuration's validation, not here.
    pub fn from_points(points: &[f64]) -> Option<Trapezoid> {
        match *points {
            [a, b, d] => Some(Trapezoid { a, b, c: b, d }),
            [a, b, c, d] => Some(Trapezoid { a, b, c, d }),
            _ => None,
        }
    }

    /// Degree of membership of `x`, in `[0, 1]`.
    #[inline]
    pub fn degree(&self, x: f64) -> f64 {
        if x < self.b {
            // `x <= a` also covers the vertical step of a left shoulder (a == b)
            if x <= self.a {
                0.0
            } else {
                (x - self.a) / (self.b - self.a)
            }
        } else if x > self.c {
            if x >= self.d {
                0.0
            } else {
                (self.d - x) / (self.d - self.c)
            }
        } else {
            1.0
        }
    }

    /// `min(level, μ(y))` continued as one straight line over an interval that contains no
    /// vertex and no clip crossing; returned as its values at `y0` and `y1`.
    fn clipped_line(&self, level: f64, y0: f64, y1: f64) -> (f64, f64) {
        let m = 0.5 * (y0 + y1);
        let (v0, v1) = if m <= self.a || m >= self.d {
            (0.0, 0.0)
        } else if m < self.b {
            let s = 1.0 / (self.b - self.a);
            ((y0 - self.a) * s, (y1 - self.a) * s)
        } else if m > self.c {
            let s = 1.0 / (self.d - self.c);
            ((self.d - y0) * s, (self.d - y1) * s)
        } else {
            (1.0, 1.0)
        };
        if 0.5 * (v0 + v1) >= level {
            (level, level)
        } else {
            (v0, v1)
        }
    }
}

/// Reusable buffers so that exact inference does not allocate per call.
#[derive(Clone, Debug, Default)]
pub struct CentroidScratch {
    breakpoints: Vec<f64>,
    lines: Vec<(f64, f64)>,
    crossings: Vec<f64>,
}

/// Exact centroid of `y ↦ max_k min(levels[k], sets[k](y))` (Mamdani min-implication, max
/// aggregation). The aggregate is piecewise linear; it is split at every set vertex, every
/// clip-level crossing and every pairwise crossing of the clipped sets, and each linear piece
/// is integrated in closed form. `None` when the aggregate has zero area (no rule fires).
pub fn clipped_centroid(
    sets: &[Trapezoid],
    levels: &[f64],
    scratch: &mut CentroidScratch,
) -> Option<f64> {
    let CentroidScratch {
        breakpoints,
        lines,
        crossings,
    } = scratch;
    breakpoints.clear();
    for (set, &level) in sets.iter().zip(levels) {
        if level.is_nan() || level <= 0.0 {
            continue;
        }
        breakpoints.extend_from_slice(&[set.a, set.b, set.c, set.d]);
        if level < 1.0 {
            if set.b > set.a {
                breakpoints.push(set.a + level * (set.b - set.a));
            }
            if set.d > set.c {
                breakpoints.push(set.d - level * (set.d - set.c));
            }
        }
    }
    if breakpoints.is_empty() {
        return None;
    }
    breakpoints.sort_unstable_by(f64::total_cmp);
    breakpoints.dedup();

    let mut area = 0.0;
    let mut moment = 0.0;
    for pair in breakpoints.windows(2) {
        let (y0, y1) = (pair[0], pair[1]);
        if y1 <= y0 {
            continue;
        }
        lines.clear();
        for (set, &level) in sets.iter().zip(levels.iter()) {
            if level > 0.0 {
                let line = set.clipped_line(level, y0, y1);
                if line.0 > 0.0 || line.1 > 0.0 {
                    lines.push(line);
                }
            }
        }
        if lines.is_empty() {
            continue;
        }
        // the upper envelope of straight lines changes line only where two of them cross
        crossings.clear();
        crossings.push(0.0);
        for (i, p) in lines.iter().enumerate() {
            for q in &lines[i + 1..] {
                let d0 = p.0 - q.0;
                let d1 = p.1 - q.1;
                if (d0 < 0.0 && d1 > 0.0) || (d0 > 0.0 && d1 < 0.0) {
                    crossings.push(d0 / (d0 - d1));
                }
            }
        }
        crossings.push(1.0);
        crossings.sort_unstable_by(f64::total_cmp);
        let h = y1 - y0;
        for t in crossings.windows(2) {
            let (t0, t1) = (t[0], t[1]);
            if t1 <= t0 {
                continue;
            }
            let tm = 0.5 * (t0 + t1);
            let top = lines
                .iter()
                .copied()
                .max_by(|p, q| (p.0 + (p.1 - p.0) * tm).total_cmp(&(q.0 + (q.1 - q.0) * tm)))
                .unwrap_or((0.0, 0.0));
            let f0 = top.0 + (top.1 - top.0) * t0;
            let f1 = top.0 + (top.1 - top.0) * t1;
            let (ya, yb) = (y0 + h * t0, y0 + h * t1);
            let w = yb - ya;
            area += 0.5 * w * (f0 + f1);
            moment += w / 6.0 * (f0 * (2.0 * ya + yb) + f1 * (ya + 2.0 * yb));
        }
    }
    if area > 1e-300 {
        let lo = breakpoints[0];
        let hi = breakpoints[breakpoints.len() - 1];
        // rounding can push the quotient a hair outside the support
        Some((moment / area).clamp(lo, hi))
    } else {
        None
    }
}
