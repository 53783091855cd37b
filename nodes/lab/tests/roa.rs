//! Bisection for the largest initial tilt against a brute-force grid of single runs: they
//! agree to one grid step, for each of the paper's controllers.

use lab::batch::Pool;
use lab::config::{Configurator, Override};
use lab::roa::{bisect, grid_edge, survives};
use params::ParameterSet;

fn configurator() -> Configurator {
    let mut set = ParameterSet::new();
    if let Some(defaults) = controller::registry::defaults_file("controller") {
        set.load_str(&defaults, "defaults").unwrap();
    }
    let preset = balancebot_config::preset("nonlinear-12v").unwrap();
    for file in [
        balancebot_config::ROBOT,
        preset,
        balancebot_config::SCENARIOS[0],
    ] {
        set.load_str(file.text, file.path).unwrap();
    }
    // 4 s runs keep the test short; the fall, if any, comes within the first second
    set.set_override("balancebot", "duration_s", "4").unwrap();
    Configurator::new(set).unwrap()
}

fn tilt(v: f64) -> Vec<Override> {
    vec![
        Override {
            node: "plant_sim".into(),
            key: "initial_state.tilt_rad".into(),
            value: v,
        },
        Override {
            node: "disturbance".into(),
            key: "amplitude".into(),
            value: 0.0,
        },
    ]
}

#[test]
fn bisection_agrees_with_the_grid_to_one_step() {
    let c = configurator();
    let n = 31;
    let max = 0.75;
    let step = max / (n - 1) as f64;
    let values: Vec<f64> = (0..n).map(|i| i as f64 * step).collect();
    for controller in ["pd", "lqr", "smc", "flc"] {
        let mut pool = Pool::default();
        let survived: Vec<bool> = values
            .iter()
            .map(|&v| survives(&c, controller, &tilt(v), &mut pool).unwrap())
            .collect();
        let edge = grid_edge(&values, &survived).expect("upright survives");
        assert!(
            edge < max,
            "{controller}: every tilt up to {max} survived: widen the grid"
        );
        let b = bisect(0.0, max, 1e-4, |v| {
            survives(&c, controller, &tilt(v), &mut pool)
        })
        .unwrap();
        let found = b.estimate().unwrap();
        assert!(
            (found - edge).abs() <= step,
            "{controller}: bisection {found} rad, grid edge {edge} rad (step {step})"
        );
        assert!(b.fails_at.unwrap() - b.survives_at.unwrap() <= 1e-4);
    }
}
