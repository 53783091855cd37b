//! The report's figures: θ(t) and x(t) as in the paper's Fig. 12, and V(t), which the paper does
//! not plot; each as SVG and PNG, one series per controller.

use crate::format::{fixed3, trim};
use crate::plot::{self, Chart, Series};
use crate::scenario::Run;
use crate::setup::Setup;
use disturbance::ProfileKind;
use std::path::{Path, PathBuf};

/// The figures, by file stem, with the alt text report.md gives them.
pub const FIGURES: [(&str, &str); 3] = [
    ("fig12_theta", "tilt θ(t)"),
    ("fig12_x", "position x(t)"),
    ("voltage", "control voltage V(t)"),
];

fn series_of<'a>(
    runs: &'a [Run],
    names: &'a [String],
    get: fn(&Run) -> Vec<f64>,
) -> Vec<Series<'a>> {
    runs.iter()
        .zip(names)
        .enumerate()
        .map(|(i, (run, name))| Series {
            label: name.as_str(),
            colour: plot::colour(i),
            points: run.trajectory.times_s().into_iter().zip(get(run)).collect(),
        })
        .collect()
}

/// The span of a pulse disturbance and its label, for the shading.
fn disturbance_span(setup: &Setup) -> Option<(f64, f64, String)> {
    let d = setup.disturbance.as_ref()?;
    if d.profile != ProfileKind::Pulse {
        return None;
    }
    let start = d.start_s?;
    let duration = d.duration_s?;
    let amplitude = d.amplitude.unwrap_or(0.0);
    Some((
        start,
        start + duration,
        format!(
            "impulse: {} {} for {} s",
            trim(amplitude),
            d.injection.unit(),
            trim(duration)
        ),
    ))
}

/// Writes the figures into `dir`; returns their files and one note per clipped series.
pub fn write(
    setup: &Setup,
    runs: &[Run],
    dir: &Path,
) -> Result<(Vec<PathBuf>, Vec<String>), String> {
    let names: Vec<String> = runs.iter().map(|r| r.title().to_string()).collect();
    let span = disturbance_span(setup);
    let shaded = span.as_ref().map(|(a, b, l)| (*a, *b, l.as_str()));
    let title_tail = format!(
        "{} plant, preset {}",
        setup.plant.model.name(),
        setup.preset
    );
    let charts = [
        (
            FIGURES[0].0,
            format!("Tilt θ(t) after the impulse ({title_tail})"),
            "tilt θ (rad)",
            series_of(runs, &names, |r| r.trajectory.tilts_rad()),
        ),
        (
            FIGURES[1].0,
            format!("Position x(t) after the impulse ({title_tail})"),
            "position x (cm)",
            series_of(runs, &names, |r| {
                r.trajectory
                    .positions_m()
                    .iter()
                    .map(|x| x * 100.0)
                    .collect()
            }),
        ),
        (
            FIGURES[2].0,
            format!("Control voltage V(t) ({title_tail})"),
            "motor voltage V (V)",
            series_of(runs, &names, |r| r.trajectory.applied_voltages_v()),
        ),
    ];
    let mut files = Vec::new();
    let mut notes = Vec::new();
    for (stem, title, y_label, series) in charts {
        let chart = Chart {
            title: &title,
            x_label: "time t (s)",
            y_label,
            shaded,
            series,
        };
        let (written, drawn) = plot::write_both(&chart, dir, stem)?;
        files.extend(written);
        for (label, lo, hi) in drawn.clipped {
            notes.push(format!(
                "In `{stem}`, {label} is clipped at the plot's edge so that the others stay readable: it spans {} to {} {} (the axis shows {} to {}).",
                fixed3(lo),
                fixed3(hi),
                y_label
                    .rsplit_once('(')
                    .map(|(_, u)| u.trim_end_matches(')'))
                    .unwrap_or(""),
                fixed3(drawn.y_range.0),
                fixed3(drawn.y_range.1)
            ));
        }
    }
    Ok((files, notes))
}
