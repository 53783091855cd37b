//! Time plots of several runs in one chart (the paper's Fig. 12 and the control voltage), as SVG
//! and PNG.
//!
//! Text is laid out and rasterised with an embedded DejaVu Sans (plotters' `ab_glyph` feature),
//! so the plots need no system fonts and no C libraries: they look the same on every machine.
//!
//! A chart keeps every series readable: when one series goes more than [`CLIP_RATIO`] times
//! further from zero than any other (a diverging or drifting response), the y range is fitted
//! to the others, the outlier is drawn clipped at the edge of the plot, and its legend entry
//! says so and gives its true extreme.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// Size of every plot, pixels (the PNG's size; the SVG's viewport).
pub const PLOT_SIZE: (u32, u32) = (1100, 520);

/// A series that reaches this many times further from zero than every other is clipped.
pub const CLIP_RATIO: f64 = 3.0;

/// Most points drawn per series: the samples are reduced to the minimum and maximum of each of
/// `MAX_POINTS / 2` time buckets, which keeps every peak.
const MAX_POINTS: usize = 2400;

/// Series colours in order (the Tableau 10 palette, which stays distinct for colour-blind
/// readers): PD, LQR, SMC, FLC take the first four, as in every report so far, and further
/// controllers the next ones.
pub const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The colour of the `index`-th series (the palette repeats after ten).
pub fn colour(index: usize) -> RGBColor {
    COLOURS[index % COLOURS.len()]
}

/// One line of a chart.
pub struct Series<'a> {
    pub label: &'a str,
    pub colour: RGBColor,
    /// `(t, y)` in the chart's units.
    pub points: Vec<(f64, f64)>,
}

/// What a chart shows.
pub struct Chart<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// A time span to shade (the disturbance), with its legend text.
    pub shaded: Option<(f64, f64, &'a str)>,
    pub series: Vec<Series<'a>>,
}

/// What was drawn: the y range and which series were clipped to fit it.
#[derive(Clone, Debug, PartialEq)]
pub struct Drawn {
    pub y_range: (f64, f64),
    /// Labels of the clipped series with their true minimum and maximum.
    pub clipped: Vec<(String, f64, f64)>,
}

/// The family name the embedded font is registered under.
pub const FONT: &str = "sans-serif";

/// Registers the embedded DejaVu Sans as [`FONT`] (once); call before drawing text.
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // the bytes are a valid TrueType font shipped by the `dejavu` crate
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

/// Keeps the minimum and maximum of each time bucket, in time order.
pub fn decimate(points: &[(f64, f64)], max_points: usize) -> Vec<(f64, f64)> {
    if points.len() <= max_points || max_points < 4 {
        return points.to_vec();
    }
    let buckets = max_points / 2;
    let mut out = Vec::with_capacity(buckets * 2 + 2);
    let size = points.len().div_ceil(buckets);
    for chunk in points.chunks(size) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        let (first, second) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[first]);
        if second != first {
            out.push(chunk[second]);
        }
    }
    if let (Some(last), Some(kept)) = (points.last(), out.last())
        && last != kept
    {
        out.push(*last);
    }
    out
}

fn extent(points: &[(f64, f64)]) -> (f64, f64) {
    points
        .iter()
        .filter(|p| p.1.is_finite())
        .fold((0.0f64, 0.0f64), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)))
}

/// The y range (always holding 0) and the series to clip: see the module doc.
pub fn y_range(series: &[Series]) -> (f64, f64, Vec<usize>) {
    let extents: Vec<(f64, f64)> = series.iter().map(|s| extent(&s.points)).collect();
    let reach: Vec<f64> = extents.iter().map(|e| e.0.abs().max(e.1.abs())).collect();
    let mut clipped = Vec::new();
    if series.len() > 1 {
        let mut order: Vec<usize> = (0..series.len()).collect();
        order.sort_by(|&a, &b| reach[b].total_cmp(&reach[a]));
        let second = reach[order[1]];
        if second > 0.0 && reach[order[0]] > CLIP_RATIO * second {
            clipped.push(order[0]);
        }
    }
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for (i, e) in extents.iter().enumerate() {
        if !clipped.contains(&i) {
            lo = lo.min(e.0);
            hi = hi.max(e.1);
        }
    }
    if hi - lo <= f64::MIN_POSITIVE {
        // every series is flat at zero
        return (-1.0, 1.0, clipped);
    }
    let pad = 0.08 * (hi - lo);
    // room above for the legend
    (lo - pad, hi + pad + 0.32 * (hi - lo), clipped)
}

/// Digits after the decimal point that tell ticks `step` apart.
fn decimals(span: f64) -> usize {
    let step = span / 8.0;
    if step <= 0.0 || !step.is_finite() {
        return 2;
    }
    (-step.log10().floor()).clamp(0.0, 6.0) as usize
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, chart: &Chart) -> Result<Drawn, String>
where
    DB::ErrorType: 'static,
{
    let fail = |e: DrawingAreaErrorKind<DB::ErrorType>| format!("plot `{}`: {e:?}", chart.title);
    let (y0, y1, clip) = y_range(&chart.series);
    let t_end = chart
        .series
        .iter()
        .filter_map(|s| s.points.last().map(|p| p.0))
        .fold(0.0f64, f64::max)
        .max(f64::MIN_POSITIVE);
    let t_start = chart
        .series
        .iter()
        .filter_map(|s| s.points.first().map(|p| p.0))
        .fold(t_end, f64::min);
    root.fill(&WHITE).map_err(fail)?;
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(chart.title, (FONT, 24))
        .margin(16)
        .margin_right(28)
        .x_label_area_size(56)
        .y_label_area_size(92);
    let mut plot = builder
        .build_cartesian_2d(t_start..t_end, y0..y1)
        .map_err(fail)?;
    // as many decimals as the axis' ticks need (a 10 s time axis has none; a push of 0.05 to
    // 0.5 s, a tilt of 0 to 1 rad have some), and no "-0.000"
    let tick = |decimals: usize| {
        move |v: &f64| {
            let text = format!("{:.*}", decimals, v + 0.0);
            if text
                .trim_start_matches('-')
                .chars()
                .all(|c| c == '0' || c == '.')
            {
                text.trim_start_matches('-').to_string()
            } else {
                text
            }
        }
    };
    let y_format = tick(decimals(y1 - y0));
    let x_format = tick(decimals(t_end - t_start));
    plot.configure_mesh()
        .x_desc(chart.x_label)
        .y_desc(chart.y_label)
        .x_labels(12)
        .y_labels(9)
        .x_label_formatter(&x_format)
        .y_label_formatter(&y_format)
        .label_style((FONT, 17))
        .axis_desc_style((FONT, 19))
        .light_line_style(TRANSPARENT)
        .bold_line_style(RGBColor(222, 222, 222))
        .draw()
        .map_err(fail)?;
    if let Some((from, to, label)) = chart.shaded {
        let shade = RGBColor(120, 120, 120).mix(0.18);
        plot.draw_series(std::iter::once(Rectangle::new(
            [(from, y0), (to, y1)],
            shade.filled(),
        )))
        .map_err(fail)?
        .label(label)
        .legend(move |(x, y)| Rectangle::new([(x, y - 7), (x + 24, y + 7)], shade.filled()));
    }
    // zero line
    plot.draw_series(LineSeries::new(
        [(t_start, 0.0), (t_end, 0.0)],
        BLACK.mix(0.45).stroke_width(1),
    ))
    .map_err(fail)?;
    let mut clipped = Vec::new();
    let count = chart.series.len();
    for (i, series) in chart.series.iter().enumerate() {
        let colour = series.colour;
        // later lines are thinner, so a line drawn over an earlier one leaves its edges visible
        let width = ((count - i) as u32 + 1).clamp(2, 5);
        let style = colour.stroke_width(width);
        let label = if clip.contains(&i) {
            let (lo, hi) = extent(&series.points);
            clipped.push((series.label.to_string(), lo, hi));
            let far = if lo.abs() > hi.abs() { lo } else { hi };
            format!(
                "{} (clipped, reaches {})",
                series.label,
                y_format_wide(far, chart.y_label)
            )
        } else {
            series.label.to_string()
        };
        let points: Vec<(f64, f64)> = decimate(&series.points, MAX_POINTS)
            .into_iter()
            .filter(|p| p.1.is_finite())
            .collect();
        let segments = inside(&points, y0, y1);
        for (n, segment) in segments.into_iter().enumerate() {
            let drawn = plot
                .draw_series(LineSeries::new(segment, style))
                .map_err(fail)?;
            if n == 0 {
                drawn
                    .label(label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            }
        }
    }
    plot.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 17))
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(160, 160, 160))
        .margin(12)
        .draw()
        .map_err(fail)?;
    root.present().map_err(fail)?;
    Ok(Drawn {
        y_range: (y0, y1),
        clipped,
    })
}

/// The parts of a polyline inside `lo..=hi`, each ending where it crosses the edge (a line
/// leaving the plot ends at the edge instead of running along it).
pub fn inside(points: &[(f64, f64)], lo: f64, hi: f64) -> Vec<Vec<(f64, f64)>> {
    let within = |y: f64| (lo..=hi).contains(&y);
    let crossing = |a: (f64, f64), b: (f64, f64)| {
        let edge = if a.1 > hi || b.1 > hi { hi } else { lo };
        let f = if b.1 == a.1 {
            0.0
        } else {
            (edge - a.1) / (b.1 - a.1)
        };
        (a.0 + f.clamp(0.0, 1.0) * (b.0 - a.0), edge)
    };
    let mut segments = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for (k, &p) in points.iter().enumerate() {
        let previous = k.checked_sub(1).map(|j| points[j]);
        match (within(p.1), previous) {
            (true, Some(q)) if !within(q.1) => current.push(crossing(q, p)),
            (false, Some(q)) if within(q.1) => {
                current.push(crossing(q, p));
                segments.push(std::mem::take(&mut current));
                continue;
            }
            (false, _) => continue,
            _ => {}
        }
        current.push(p);
    }
    if !current.is_empty() {
        segments.push(current);
    }
    if segments.is_empty() {
        // entirely outside: an empty line still gets its legend entry
        segments.push(vec![]);
    }
    segments
}

/// `−25.6 cm` from a value and an axis label ending in `(unit)`.
fn y_format_wide(value: f64, axis_label: &str) -> String {
    let unit = axis_label
        .rsplit_once('(')
        .and_then(|(_, u)| u.strip_suffix(')'))
        .unwrap_or("");
    let text = if value.abs() >= 10.0 {
        format!("{value:.1}")
    } else if value.abs() >= 0.1 {
        format!("{value:.2}")
    } else {
        format!("{value:.4}")
    };
    format!("{} {unit}", text.replace('-', "−"))
        .trim()
        .to_string()
}

/// The chart as an SVG document.
pub fn svg(chart: &Chart) -> Result<(String, Drawn), String> {
    register_font();
    let mut text = String::new();
    let drawn = {
        let root = SVGBackend::with_string(&mut text, PLOT_SIZE).into_drawing_area();
        draw(root, chart)?
    };
    Ok((text, drawn))
}

/// Writes the chart as a PNG of [`PLOT_SIZE`].
pub fn png(chart: &Chart, path: &Path) -> Result<Drawn, String> {
    register_font();
    let root = BitMapBackend::new(path, PLOT_SIZE).into_drawing_area();
    draw(root, chart)
}

/// Writes `stem.svg` and `stem.png` in `dir`; returns the two paths and what was drawn.
pub fn write_both(
    chart: &Chart,
    dir: &Path,
    stem: &str,
) -> Result<(Vec<std::path::PathBuf>, Drawn), String> {
    let svg_path = dir.join(format!("{stem}.svg"));
    let png_path = dir.join(format!("{stem}.png"));
    let (text, drawn) = svg(chart)?;
    std::fs::write(&svg_path, text).map_err(|e| format!("{}: {e}", svg_path.display()))?;
    png(chart, &png_path)?;
    Ok((vec![svg_path, png_path], drawn))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_peaks_and_ends() {
        let points: Vec<(f64, f64)> = (0..10_001)
            .map(|i| {
                let t = i as f64 * 0.001;
                (t, if i == 4321 { 5.0 } else { t.sin() })
            })
            .collect();
        let reduced = decimate(&points, 200);
        assert!(reduced.len() <= 202);
        assert!(reduced.contains(&points[4321]));
        assert_eq!(reduced.first(), points.first());
        assert_eq!(reduced.last(), points.last());
        assert!(reduced.windows(2).all(|w| w[0].0 < w[1].0));
    }

    #[test]
    fn an_outlier_is_clipped_and_the_rest_fill_the_range() {
        let s = |label, peak: f64| Series {
            label,
            colour: COLOURS[0],
            points: vec![(0.0, 0.0), (1.0, peak), (2.0, 0.0)],
        };
        let (lo, hi, clipped) = y_range(&[s("a", 1.0), s("b", -2.0), s("c", -25.0)]);
        assert_eq!(clipped, vec![2]);
        assert!(lo < -2.0 && lo > -3.0, "{lo}");
        assert!(hi > 1.0 && hi < 3.0, "{hi}");
        let (_, _, clipped) = y_range(&[s("a", 1.0), s("b", -2.0), s("c", -5.0)]);
        assert!(clipped.is_empty());
    }
}
