//! The nonlinear plant against numbers from an independent scipy integration of eq. 1–2.
//!
//! The reference states were computed with `tests/python/test_plant_scipy.py`'s numpy model
//! (written in the paper's coordinates, θₚ from hanging) and `solve_ivp(DOP853, rtol = atol =
//! 1e-12)` over each 1 ms zero-order-hold interval, for the same voltage profile as below. This
//! test runs without the CLI; the python test checks the CLI end to end.

use plant_sim::nonlinear::NonlinearPlant;
use plant_sim::simulator::Simulator;
use plant_sim::{PlantInput, State};

/// `INITIAL_TILT_RAD` of `test_plant_scipy.py`: a forward lean.
const INITIAL_TILT_RAD: f64 = 0.01;

/// Mirror of `voltage_profile` in `test_plant_scipy.py`.
fn voltage_profile(t: f64) -> f64 {
    if t < 0.05 {
        0.0
    } else if t < 0.15 {
        -2.0
    } else if t < 0.25 {
        1.0
    } else {
        0.8 * (2.0 * std::f64::consts::PI * 4.0 * (t - 0.25)).sin()
    }
}

/// (sample index at 1 ms, [x, ẋ, θ, θ̇]) from scipy, project convention, starting from
/// [`INITIAL_TILT_RAD`].
const REFERENCE: [(usize, [f64; 4]); 5] = [
    (
        100,
        [
            -0.0008780738599869627,
            -0.028280982970646126,
            0.008371750116866306,
            -0.24372451925823607,
        ],
    ),
    (
        200,
        [
            -0.004487777957183857,
            -0.021082220069709886,
            -0.03917083256773379,
            -0.4912635378792304,
        ],
    ),
    (
        300,
        [
            -0.0038181745323081573,
            0.03609136977520884,
            -0.11629566742825004,
            -1.3654311852514365,
        ],
    ),
    (
        400,
        [
            0.004340726106756336,
            0.13066081816272507,
            -0.40427180060361456,
            -5.2175562036191385,
        ],
    ),
    (
        460,
        [
            0.012878728386565555,
            0.12915495940401106,
            -0.8524500985561141,
            -9.913343304663368,
        ],
    ),
];

#[test]
fn matches_scipy_dop853_reference() {
    let dt = 0.001;
    let mut sim = Simulator::new(
        Box::new(NonlinearPlant::table1()),
        State {
            tilt_rad: INITIAL_TILT_RAD,
            ..State::UPRIGHT
        },
        dt,
        None,
    )
    .expect("valid simulator");
    let mut checked = 0;
    let mut worst = 0.0_f64;
    for k in 0..=460usize {
        if let Some((_, want)) = REFERENCE.iter().find(|(i, _)| *i == k) {
            let got = sim.state().to_vector();
            for i in 0..4 {
                worst = worst.max((got[i] - want[i]).abs());
                assert!(
                    (got[i] - want[i]).abs() < 1e-6,
                    "sample {k}, state {i}: {} vs scipy {}",
                    got[i],
                    want[i]
                );
            }
            checked += 1;
        }
        let t = k as f64 * dt;
        sim.advance(
            PlantInput {
                voltage_v: voltage_profile(t),
                ..Default::default()
            },
            dt,
        );
    }
    assert_eq!(checked, REFERENCE.len());
    // RK4 at 1 ms is far inside the tolerance the CLI test uses
    assert!(worst < 1e-7, "worst difference {worst}");
}
