//! `balancebot compare --in-process` (no DDS needed): the report folder holds report.md, both
//! tables as CSV and the plots; the SVGs are XML with one distinctly coloured series per
//! controller (the five built-in ones), the PNGs decode at the expected size and are not blank,
//! the CSVs hold the controllers and the paper's values where it has them.

use balancebot::plot::PLOT_SIZE;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

const PLOTS: [&str; 3] = ["fig12_theta", "fig12_x", "voltage"];

/// One in-process comparison per plant, shared by the tests.
fn report(plant: &'static str) -> &'static Path {
    static PAPER: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    static NONLINEAR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let cell = if plant == "paper-linear" {
        &PAPER
    } else {
        &NONLINEAR
    };
    &cell
        .get_or_init(|| {
            let tmp = tempfile::tempdir().unwrap();
            let out = tmp.path().join("report");
            let result = Command::new(env!("CARGO_BIN_EXE_balancebot"))
                .args(["compare", "--scenario", "paper-impulse", "--plant", plant])
                .args(["--in-process", "--format", "csv", "--out"])
                .arg(&out)
                .output()
                .expect("balancebot starts");
            assert!(
                result.status.success(),
                "compare failed: {}",
                String::from_utf8_lossy(&result.stderr)
            );
            let stdout = String::from_utf8(result.stdout).unwrap();
            assert!(
                stdout.starts_with("controller,signal,metric,unit,value\n"),
                "{stdout}"
            );
            (tmp, out)
        })
        .1
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn the_folder_holds_the_report_the_tables_and_the_plots() {
    let dir = report("paper-linear");
    let mut expected = vec![
        "report.md".to_string(),
        "table4_x.csv".into(),
        "table5_theta.csv".into(),
    ];
    for stem in PLOTS {
        expected.push(format!("{stem}.svg"));
        expected.push(format!("{stem}.png"));
    }
    for name in ["pd", "lqr", "smc", "flc"] {
        expected.push(format!("trajectory-{name}.csv"));
    }
    for name in &expected {
        let path = dir.join(name);
        assert!(
            path.metadata().map(|m| m.len() > 0).unwrap_or(false),
            "{} missing or empty",
            path.display()
        );
    }
    let md = read(&dir.join("report.md"));
    for needle in [
        "Table 4",
        "Table 5",
        "(1.52)",
        "(0.98)",
        "## Setup",
        "## Differences from the paper",
        "![tilt θ(t)](fig12_theta.png)",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle:?}");
    }
}

#[test]
fn the_differences_are_written_from_what_the_run_measured() {
    let md = read(&report("paper-linear").join("report.md"));
    let differences = md
        .split("## Differences from the paper, and why")
        .nth(1)
        .unwrap();
    for needle in [
        // eq. 5 is not derivable from Table 1: both eigenvalue sets, computed
        "not derivable from Table 1",
        "+9.490",
        "+13.84",
        // the tilt-only controllers leave x at an offset
        "PD, SMC and FLC regulate θ alone",
        // Table 3's LQR gain: the slow pole
        "−0.0225 rad/s",
        // Table 3's SMC surface
        "−68.66",
        "−0.04547 ± 0.05826j",
        "≈ 22 s time constant",
        // the impulse reading
        "1.05 N for 0.2 s",
        "by 1.00 cm in 0.2 s",
        // the settling band
        "within 2 % of its own peak deviation",
        // Table 5's unit
        "Table 5 labels its limits in cm",
    ] {
        assert!(
            differences.contains(needle),
            "differences lack {needle:?}:\n{differences}"
        );
    }
}

#[test]
fn the_nonlinear_report_explains_the_retuned_plant() {
    let md = read(&report("nonlinear").join("report.md"));
    assert!(md.contains("Table 1's parameters"), "{md}");
    assert!(md.contains("closes an outer position loop"), "{md}");
    assert!(md.contains("saturates the motor at ±12 V"), "{md}");
}

#[test]
fn the_default_comparison_compares_four_different_controllers() {
    let dir = report("nonlinear");
    for file in ["table4_x.csv", "table5_theta.csv"] {
        let rows = csv_rows(&dir.join(file));
        let columns: Vec<Vec<&str>> = [2, 4, 6, 8]
            .iter()
            .map(|&c| rows[1..].iter().map(|r| r[c].as_str()).collect())
            .collect();
        for i in 0..4 {
            for j in i + 1..4 {
                assert_ne!(
                    columns[i], columns[j],
                    "{file}: columns {i} and {j} are identical"
                );
            }
        }
    }
    // and the report says how each was tuned
    let md = read(&dir.join("report.md"));
    assert!(md.contains("- PD: pole placement"), "{md}");
    assert!(md.contains("- LQR: continuous-time LQR"), "{md}");
}

#[test]
fn every_link_of_the_report_opens_a_file() {
    for plant in ["paper-linear", "nonlinear"] {
        let dir = report(plant);
        let md = read(&dir.join("report.md"));
        assert!(
            !md.contains("shared/"),
            "the report points outside the repository:\n{md}"
        );
        let links: Vec<&str> = md
            .split("](")
            .skip(1)
            .filter_map(|rest| rest.split_once(')').map(|(target, _)| target))
            .collect();
        assert!(links.iter().any(|l| l.ends_with("docs/model.md")), "{md}");
        for link in links {
            let target = dir.join(link);
            assert!(
                target.is_file(),
                "{plant}: report.md links to {link}, which does not open"
            );
        }
    }
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    read(path)
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn the_csvs_hold_five_controllers_beside_the_paper() {
    let dir = report("paper-linear");
    let header = "metric,unit,pd,pd_paper,lqr,lqr_paper,smc,smc_paper,flc,flc_paper,mpc,mpc_paper";
    for (file, upper_limits) in [
        ("table4_x.csv", ["1.52", "1", "0.27", "0.09"]),
        ("table5_theta.csv", ["0.98", "1", "0.14", "0.01"]),
    ] {
        let rows = csv_rows(&dir.join(file));
        assert_eq!(rows[0].join(","), header, "{file}");
        assert!(rows.iter().all(|r| r.len() == 12), "{file}: ragged");
        let row = |metric: &str| {
            rows.iter()
                .find(|r| r[0] == metric)
                .unwrap_or_else(|| panic!("{file}: no {metric}"))
        };
        let upper = row("upper_limit");
        assert_eq!(
            [&upper[3], &upper[5], &upper[7], &upper[9]],
            upper_limits.each_ref(),
            "{file}: paper's upper limits"
        );
        // this run's values are numbers for every controller
        for column in [2, 4, 6, 8, 10] {
            upper[column]
                .parse::<f64>()
                .unwrap_or_else(|_| panic!("{file}: {:?}", upper[column]));
        }
        // the paper has no MPC
        assert_eq!(upper[11], "", "{file}: a paper value for the MPC");
        assert_eq!(row("settling_time")[1], "s");
    }
    // Table 4 is in cm: PD's x ends ≈ 4 cm from where it started
    let rows = csv_rows(&dir.join("table4_x.csv"));
    let sse: f64 = rows.iter().find(|r| r[0] == "steady_state_error").unwrap()[2]
        .parse()
        .unwrap();
    assert!((1.0..10.0).contains(&sse), "{sse}");
}

/// The colours of the polylines with more than `min_points` points (the data series, not the
/// legend's or the axes' short lines).
fn series_colours(svg: &str, min_points: usize) -> Vec<String> {
    let doc = roxmltree::Document::parse(svg).expect("the SVG parses as XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants()
        .filter(|n| matches!(n.tag_name().name(), "polyline" | "path"))
        .filter(|n| {
            let points = n.attribute("points").or(n.attribute("d")).unwrap_or("");
            points.split_whitespace().count() > min_points
        })
        .filter_map(|n| n.attribute("stroke").map(str::to_lowercase))
        .collect()
}

#[test]
fn every_svg_has_five_series_of_distinct_colours() {
    for plant in ["paper-linear", "nonlinear"] {
        let dir = report(plant);
        for stem in PLOTS {
            let svg = read(&dir.join(format!("{stem}.svg")));
            let colours: BTreeSet<String> = series_colours(&svg, 50).into_iter().collect();
            assert_eq!(colours.len(), 5, "{plant} {stem}: {colours:?}");
            let doc = roxmltree::Document::parse(&svg).unwrap();
            let texts: Vec<String> = doc
                .descendants()
                .filter(|n| n.tag_name().name() == "text")
                .map(|n| n.text().unwrap_or("").trim().to_string())
                .collect();
            for label in ["PD", "LQR", "SMC", "FLC", "MPC"] {
                assert!(
                    texts.iter().any(|t| t.starts_with(label)),
                    "{plant} {stem}: no legend {label} in {texts:?}"
                );
            }
            assert!(
                texts.iter().any(|t| t == "time t (s)"),
                "{plant} {stem}: x axis label"
            );
            let unit = match stem {
                "fig12_theta" => "tilt θ (rad)",
                "fig12_x" => "position x (cm)",
                _ => "motor voltage V (V)",
            };
            assert!(
                texts.iter().any(|t| t == unit),
                "{plant} {stem}: no {unit:?}"
            );
        }
    }
}

#[test]
fn every_png_decodes_at_the_plot_size_and_is_not_blank() {
    for plant in ["paper-linear", "nonlinear"] {
        let dir = report(plant);
        for stem in PLOTS {
            let path = dir.join(format!("{stem}.png"));
            let decoder = png::Decoder::new(std::fs::File::open(&path).unwrap());
            let mut reader = decoder.read_info().expect("a PNG header");
            let mut buffer = vec![0; reader.output_buffer_size()];
            let info = reader.next_frame(&mut buffer).expect("a PNG frame");
            assert_eq!((info.width, info.height), PLOT_SIZE, "{}", path.display());
            let pixels = &buffer[..info.buffer_size()];
            let channels = info.color_type.samples();
            let mut colours = BTreeSet::new();
            let mut non_white = 0usize;
            for px in pixels.chunks(channels) {
                let rgb = (px[0], px[1], px[2 % channels]);
                if rgb != (255, 255, 255) {
                    non_white += 1;
                }
                colours.insert(rgb);
            }
            let total = pixels.len() / channels;
            assert!(
                non_white > total / 100,
                "{}: only {non_white} of {total} pixels drawn",
                path.display()
            );
            // the four series colours (Tableau 10) appear
            for series in [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)] {
                assert!(
                    colours.contains(&series),
                    "{}: no pixel of {series:?}",
                    path.display()
                );
            }
        }
    }
}
