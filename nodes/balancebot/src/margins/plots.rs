//! Bode and Nyquist plots of the loops, every controller in one chart (SVG and PNG, the
//! embedded font of [`crate::plot`], the controllers' colours of the comparison plots).

use super::{ControllerMargins, MarginsReport};
use crate::plot::{FONT, colour, register_font};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Size of the Bode plot (two panels), pixels.
pub const BODE_SIZE: (u32, u32) = (1100, 860);
/// Size of the Nyquist plot, pixels.
pub const NYQUIST_SIZE: (u32, u32) = (900, 820);

/// The Nyquist plot's window: `Re L ∈ [−3, 1]`, `Im L ∈ [−2, 2]` (around −1, where margins
/// are read; the curves leave it where `|L|` is large).
const NYQUIST_RE: (f64, f64) = (-3.0, 1.0);
const NYQUIST_IM: (f64, f64) = (-2.0, 2.0);

/// `20·log10|L|` and the unwrapped phase in degrees, per point.
fn bode_data(c: &ControllerMargins) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::with_capacity(c.frequency_response.len());
    let mut previous: Option<f64> = None;
    for p in &c.frequency_response {
        let magnitude_db = 20.0 * p.re.hypot(p.im).log10();
        let mut phase = p.im.atan2(p.re).to_degrees();
        if let Some(last) = previous {
            phase -= 360.0 * ((phase - last) / 360.0).round();
        }
        previous = Some(phase);
        out.push((p.omega_rad_s, magnitude_db, phase));
    }
    // start the phase in (−360°, 0°], as a loop with integrators is usually drawn
    if let Some(&(_, _, first)) = out.first() {
        let shift = 360.0 * (first / 360.0).ceil();
        for p in &mut out {
            p.2 -= shift;
        }
    }
    out
}

fn range(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !(lo.is_finite() && hi.is_finite()) || hi - lo < 1e-9 {
        return (-1.0, 1.0);
    }
    let margin = pad * (hi - lo);
    (lo - margin, hi + margin)
}

fn draw_bode<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    report: &MarginsReport,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let fail = |e: DrawingAreaErrorKind<DB::ErrorType>| format!("Bode plot: {e:?}");
    root.fill(&WHITE).map_err(fail)?;
    let data: Vec<Vec<(f64, f64, f64)>> = report.controllers.iter().map(bode_data).collect();
    let omegas = data.iter().flatten().map(|p| p.0);
    let (w_lo, w_hi) = omegas.fold((f64::INFINITY, 0.0_f64), |(lo, hi), w| {
        (lo.min(w), hi.max(w))
    });
    let (w_lo, w_hi) = if w_lo.is_finite() && w_hi > w_lo {
        (w_lo, w_hi)
    } else {
        (1e-2, 1e3)
    };
    // magnitudes clipped to ±80 dB so an integrator's low-frequency rise does not flatten the rest
    let (m_lo, m_hi) = range(data.iter().flatten().map(|p| p.1.clamp(-80.0, 80.0)), 0.06);
    let (p_lo, p_hi) = range(data.iter().flatten().map(|p| p.2), 0.06);
    let title = format!(
        "Loop broken at the plant input, L(jω) — plant `{}`, preset `{}`",
        report.plant, report.preset
    );
    let root = root.titled(&title, (FONT, 22)).map_err(fail)?;
    let (upper, lower) = root.split_vertically(BODE_SIZE.1 as i32 / 2 - 10);
    for (panel, magnitude) in [(upper, true), (lower, false)] {
        let (y_lo, y_hi) = if magnitude {
            (m_lo, m_hi)
        } else {
            (p_lo, p_hi)
        };
        let mut chart = ChartBuilder::on(&panel)
            .margin(14)
            .margin_right(28)
            .x_label_area_size(48)
            .y_label_area_size(80)
            .build_cartesian_2d((w_lo..w_hi).log_scale(), y_lo..y_hi)
            .map_err(fail)?;
        chart
            .configure_mesh()
            .x_desc("ω (rad/s)")
            .y_desc(if magnitude { "|L| (dB)" } else { "arg L (°)" })
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .map_err(fail)?;
        // 0 dB, and −180° + k·360° within the range
        let reference: Vec<f64> = if magnitude {
            vec![0.0]
        } else {
            let first = ((y_lo + 180.0) / 360.0).ceil() as i64;
            let last = ((y_hi + 180.0) / 360.0).floor() as i64;
            (first..=last).map(|k| -180.0 + 360.0 * k as f64).collect()
        };
        for y in reference {
            chart
                .draw_series(LineSeries::new(
                    [(w_lo, y), (w_hi, y)],
                    BLACK.mix(0.5).stroke_width(1),
                ))
                .map_err(fail)?;
        }
        for (i, (c, points)) in report.controllers.iter().zip(&data).enumerate() {
            let style = colour(i).stroke_width(3);
            let series: Vec<(f64, f64)> = points
                .iter()
                .map(|p| {
                    (
                        p.0,
                        if magnitude {
                            p.1.clamp(-80.0, 80.0)
                        } else {
                            p.2
                        },
                    )
                })
                .filter(|p| p.1.is_finite())
                .collect();
            let drawn = chart
                .draw_series(LineSeries::new(series, style))
                .map_err(fail)?;
            if magnitude {
                let m = &c.margins;
                let label = format!(
                    "{}: PM {}° at {} rad/s, delay margin {} ms",
                    c.title,
                    m.phase_margin_deg.map_or("—".into(), |v| format!("{v:.1}")),
                    m.phase_margin_omega_rad_s
                        .map_or("—".into(), |v| format!("{v:.2}")),
                    m.delay_margin_s
                        .map_or("—".into(), |v| format!("{:.2}", v * 1000.0))
                );
                drawn
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            }
            // the gain crossovers
            for g in &c.margins.gain_crossovers {
                let l = points
                    .iter()
                    .min_by(|a, b| {
                        (a.0.ln() - g.omega_rad_s.ln())
                            .abs()
                            .total_cmp(&(b.0.ln() - g.omega_rad_s.ln()).abs())
                    })
                    .map(|p| if magnitude { 0.0 } else { p.2 });
                if let Some(y) = l {
                    chart
                        .draw_series(std::iter::once(Circle::new(
                            (g.omega_rad_s, y),
                            5,
                            colour(i).filled(),
                        )))
                        .map_err(fail)?;
                }
            }
        }
        if magnitude {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .label_font((FONT, 16))
                .background_style(WHITE.mix(0.9))
                .border_style(RGBColor(160, 160, 160))
                .margin(10)
                .draw()
                .map_err(fail)?;
        }
    }
    root.present().map_err(fail)?;
    Ok(())
}

/// The parts of a polyline inside the box, each cut where it crosses the edge.
pub fn clip_to_box(points: &[(f64, f64)], x: (f64, f64), y: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let inside = |p: (f64, f64)| p.0 >= x.0 && p.0 <= x.1 && p.1 >= y.0 && p.1 <= y.1;
    // Liang–Barsky: the part of segment a→b inside the box, as parameters
    let clip = |a: (f64, f64), b: (f64, f64)| -> Option<(f64, f64)> {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let mut t = (0.0_f64, 1.0_f64);
        for (p, q) in [
            (-dx, a.0 - x.0),
            (dx, x.1 - a.0),
            (-dy, a.1 - y.0),
            (dy, y.1 - a.1),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let r = q / p;
                if p < 0.0 {
                    t.0 = t.0.max(r);
                } else {
                    t.1 = t.1.min(r);
                }
            }
        }
        (t.0 <= t.1).then_some(t)
    };
    let at = |a: (f64, f64), b: (f64, f64), t: f64| (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
    let mut segments = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
            if !current.is_empty() {
                segments.push(std::mem::take(&mut current));
            }
            continue;
        }
        match clip(a, b) {
            Some((t0, t1)) => {
                if current.is_empty() {
                    current.push(at(a, b, t0));
                }
                current.push(at(a, b, t1));
                if !inside(b) {
                    segments.push(std::mem::take(&mut current));
                }
            }
            None => {
                if !current.is_empty() {
                    segments.push(std::mem::take(&mut current));
                }
            }
        }
    }
    if !current.is_empty() {
        segments.push(current);
    }
    segments
}

fn draw_nyquist<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    report: &MarginsReport,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let fail = |e: DrawingAreaErrorKind<DB::ErrorType>| format!("Nyquist plot: {e:?}");
    root.fill(&WHITE).map_err(fail)?;
    let title = format!("Nyquist: L(jω) near −1 — plant `{}`", report.plant);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 22))
        .margin(16)
        .margin_right(28)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(NYQUIST_RE.0..NYQUIST_RE.1, NYQUIST_IM.0..NYQUIST_IM.1)
        .map_err(fail)?;
    chart
        .configure_mesh()
        .x_desc("Re L")
        .y_desc("Im L")
        .x_label_formatter(&|v| format!("{v:.1}"))
        .y_label_formatter(&|v| format!("{v:.1}"))
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(fail)?;
    // the unit circle and the critical point
    let circle: Vec<(f64, f64)> = (0..=360)
        .map(|k| {
            let a = (k as f64).to_radians();
            (a.cos(), a.sin())
        })
        .collect();
    chart
        .draw_series(LineSeries::new(circle, BLACK.mix(0.3).stroke_width(1)))
        .map_err(fail)?;
    chart
        .draw_series(std::iter::once(Cross::new(
            (-1.0, 0.0),
            9,
            BLACK.stroke_width(3),
        )))
        .map_err(fail)?
        .label("−1")
        .legend(|(x, y)| Cross::new((x + 12, y), 6, BLACK.stroke_width(3)));
    for (i, c) in report.controllers.iter().enumerate() {
        let positive: Vec<(f64, f64)> = c.frequency_response.iter().map(|p| (p.re, p.im)).collect();
        let negative: Vec<(f64, f64)> = positive.iter().map(|p| (p.0, -p.1)).collect();
        let style = colour(i).stroke_width(3);
        let mirrored = colour(i).mix(0.35).stroke_width(2);
        for (n, segment) in clip_to_box(&positive, NYQUIST_RE, NYQUIST_IM)
            .into_iter()
            .enumerate()
        {
            let drawn = chart
                .draw_series(LineSeries::new(segment, style))
                .map_err(fail)?;
            if n == 0 {
                let label = format!("{} (ω > 0; paler: ω < 0)", c.title);
                drawn
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            }
        }
        for segment in clip_to_box(&negative, NYQUIST_RE, NYQUIST_IM) {
            chart
                .draw_series(LineSeries::new(segment, mirrored))
                .map_err(fail)?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font((FONT, 16))
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(160, 160, 160))
        .margin(10)
        .draw()
        .map_err(fail)?;
    root.present().map_err(fail)?;
    Ok(())
}

fn write_pair(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    draw_svg: impl Fn(DrawingArea<SVGBackend, Shift>) -> Result<(), String>,
    draw_png: impl Fn(DrawingArea<BitMapBackend, Shift>) -> Result<(), String>,
) -> Result<Vec<PathBuf>, String> {
    register_font();
    let svg_path = dir.join(format!("{stem}.svg"));
    let png_path = dir.join(format!("{stem}.png"));
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw_svg(root)?;
    }
    std::fs::write(&svg_path, text).map_err(|e| format!("{}: {e}", svg_path.display()))?;
    draw_png(BitMapBackend::new(&png_path, size).into_drawing_area())?;
    Ok(vec![svg_path, png_path])
}

/// Writes `bode.svg`, `bode.png`, `nyquist.svg` and `nyquist.png` into `dir`.
pub fn write(report: &MarginsReport, dir: &Path) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut files = write_pair(
        dir,
        "bode",
        BODE_SIZE,
        |root| draw_bode(root, report),
        |root| draw_bode(root, report),
    )?;
    files.extend(write_pair(
        dir,
        "nyquist",
        NYQUIST_SIZE,
        |root| draw_nyquist(root, report),
        |root| draw_nyquist(root, report),
    )?);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::clip_to_box;

    #[test]
    fn a_line_through_the_box_is_cut_at_its_edges() {
        let segments = clip_to_box(
            &[(-5.0, 0.0), (0.0, 0.0), (5.0, 0.0)],
            (-1.0, 1.0),
            (-1.0, 1.0),
        );
        assert_eq!(segments, vec![vec![(-1.0, 0.0), (0.0, 0.0), (1.0, 0.0)]]);
        let segments = clip_to_box(
            &[(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (0.5, 0.5)],
            (-1.0, 1.0),
            (-1.0, 1.0),
        );
        assert_eq!(segments.len(), 2);
        assert_eq!(segments[0], vec![(0.0, 0.0), (1.0, 0.0)]);
        assert_eq!(segments[1].last(), Some(&(0.5, 0.5)));
    }
}
