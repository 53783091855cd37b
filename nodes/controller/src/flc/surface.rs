//! The FLC's rule surface (paper Fig. 13b) sampled on a grid, as CSV and as an SVG heat map.

use std::fmt::Write;

/// Output voltage over a grid of (error, d(error)), in physical units.
#[derive(Clone, Debug, PartialEq)]
pub struct RuleSurface {
    /// Error samples `e = θ_ref − θ`, rad, ascending (the columns).
    pub errors_rad: Vec<f64>,
    /// d(error) samples `ė = −θ̇`, rad/s, ascending (the rows).
    pub error_rates_rad_s: Vec<f64>,
    /// Commanded voltage, V, row-major: `output_v[row * errors_rad.len() + column]`.
    pub output_v: Vec<f64>,
}

impl RuleSurface {
    /// Voltage at (`row` = d(error) index, `column` = error index).
    pub fn at(&self, row: usize, column: usize) -> f64 {
        self.output_v[row * self.errors_rad.len() + column]
    }

    /// `error,d_error,output_v` with error in rad, d_error in rad/s, one line per grid point,
    /// error varying fastest.
    pub fn to_csv(&self) -> String {
        let mut out = String::with_capacity(32 * self.output_v.len() + 32);
        out.push_str("error,d_error,output_v\n");
        for (row, de) in self.error_rates_rad_s.iter().enumerate() {
            for (column, e) in self.errors_rad.iter().enumerate() {
                let _ = writeln!(out, "{e},{de},{}", self.at(row, column));
            }
        }
        out
    }

    /// A self-contained SVG heat map: error on the horizontal axis, d(error) on the vertical
    /// axis (up = positive), a diverging colour scale (blue negative, white 0 V, red positive)
    /// symmetric about 0 V, and a labelled colour bar.
    pub fn to_svg(&self) -> String {
        const LEFT: f64 = 90.0;
        const TOP: f64 = 50.0;
        const PLOT: f64 = 400.0;
        const BAR_X: f64 = LEFT + PLOT + 40.0;
        const BAR_W: f64 = 20.0;
        let (nx, ny) = (self.errors_rad.len(), self.error_rates_rad_s.len());
        let range_v = self
            .output_v
            .iter()
            .filter(|v| v.is_finite())
            .fold(0.0_f64, |m, v| m.max(v.abs()));
        let scale = if range_v > 0.0 { range_v } else { 1.0 };
        let span = |v: &[f64]| match (v.first(), v.last()) {
            (Some(&lo), Some(&hi)) if hi > lo => (lo, hi),
            (Some(&lo), _) => (lo - 1.0, lo + 1.0),
            _ => (-1.0, 1.0),
        };
        let (ex0, ex1) = span(&self.errors_rad);
        let (dy0, dy1) = span(&self.error_rates_rad_s);

        let mut s = String::new();
        let _ = writeln!(s, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="640" height="540" viewBox="0 0 640 540" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(s, r#"<rect width="640" height="540" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{}" y="28" text-anchor="middle" font-size="15">FLC rule surface: commanded voltage (V)</text>"#,
            LEFT + PLOT / 2.0
        );
        if nx > 0 && ny > 0 {
            let cw = PLOT / nx as f64;
            let ch = PLOT / ny as f64;
            let _ = writeln!(s, r#"<g shape-rendering="crispEdges">"#);
            for row in 0..ny {
                // row 0 is the most negative d(error): drawn at the bottom
                let y = TOP + PLOT - (row + 1) as f64 * ch;
                for column in 0..nx {
                    let x = LEFT + column as f64 * cw;
                    let _ = writeln!(
                        s,
                        r#"<rect x="{x:.2}" y="{y:.2}" width="{:.2}" height="{:.2}" fill="{}"/>"#,
                        cw + 0.05,
                        ch + 0.05,
                        colour(self.at(row, column) / scale)
                    );
                }
            }
            let _ = writeln!(s, "</g>");
        }
        let _ = writeln!(
            s,
            r#"<rect x="{LEFT}" y="{TOP}" width="{PLOT}" height="{PLOT}" fill="none" stroke="black"/>"#
        );
        for k in 0..=4 {
            let f = k as f64 / 4.0;
            let x = LEFT + f * PLOT;
            let y = TOP + PLOT - f * PLOT;
            let _ = writeln!(
                s,
                r#"<line x1="{x}" y1="{}" x2="{x}" y2="{}" stroke="black"/><text x="{x}" y="{}" text-anchor="middle">{}</text>"#,
                TOP + PLOT,
                TOP + PLOT + 5.0,
                TOP + PLOT + 19.0,
                tick(ex0 + f * (ex1 - ex0))
            );
            let _ = writeln!(
                s,
                r#"<line x1="{}" y1="{y}" x2="{LEFT}" y2="{y}" stroke="black"/><text x="{}" y="{}" text-anchor="end">{}</text>"#,
                LEFT - 5.0,
                LEFT - 8.0,
                y + 4.0,
                tick(dy0 + f * (dy1 - dy0))
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">error e = θ_ref − θ (rad)</text>"#,
            LEFT + PLOT / 2.0,
            TOP + PLOT + 40.0
        );
        let _ = writeln!(
            s,
            r#"<text transform="translate(30 {}) rotate(-90)" text-anchor="middle">d(error) ė = −θ̇ (rad/s)</text>"#,
            TOP + PLOT / 2.0
        );
        // colour bar, +range at the top
        let steps = 50;
        for k in 0..steps {
            let f = k as f64 / steps as f64;
            let y = TOP + f * PLOT;
            let _ = writeln!(
                s,
                r#"<rect x="{BAR_X}" y="{y:.2}" width="{BAR_W}" height="{:.2}" fill="{}" shape-rendering="crispEdges"/>"#,
                PLOT / steps as f64 + 0.05,
                colour(1.0 - 2.0 * (f + 0.5 / steps as f64))
            );
        }
        let _ = writeln!(
            s,
            r#"<rect x="{BAR_X}" y="{TOP}" width="{BAR_W}" height="{PLOT}" fill="none" stroke="black"/>"#
        );
        for (f, v) in [(0.0, scale), (0.5, 0.0), (1.0, -scale)] {
            let _ = writeln!(
                s,
                r#"<text x="{}" y="{}">{} V</text>"#,
                BAR_X + BAR_W + 5.0,
                TOP + f * PLOT + 4.0,
                tick(if range_v > 0.0 { v } else { 0.0 })
            );
        }
        let _ = writeln!(
            s,
            r#"<text transform="translate({} {}) rotate(-90)" text-anchor="middle">output (V)</text>"#,
            BAR_X + BAR_W + 65.0,
            TOP + PLOT / 2.0
        );
        s.push_str("</svg>\n");
        s
    }
}

fn tick(v: f64) -> String {
    let t = format!("{v:.3}");
    // "−0.000" reads as a glitch on an axis
    if t.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        "0".to_string()
    } else {
        t.replace('-', "−")
    }
}

/// Diverging colour for `f` in `[−1, 1]`: blue → white → red.
fn colour(f: f64) -> String {
    let f = if f.is_nan() { 0.0 } else { f.clamp(-1.0, 1.0) };
    let (r, g, b) = if f >= 0.0 {
        (1.0, 1.0 - 0.85 * f, 1.0 - 0.85 * f)
    } else {
        (1.0 + 0.85 * f, 1.0 + 0.85 * f, 1.0)
    };
    let byte = |c: f64| (c * 255.0).round() as u8;
    format!("#{:02x}{:02x}{:02x}", byte(r), byte(g), byte(b))
}
