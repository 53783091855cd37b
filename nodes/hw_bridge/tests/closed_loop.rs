//! Closed loop through the whole core: emulator → bytes → decoder → estimator → LQR → safety → motor frame → emulator.
//!
//! This is the test that ties the protocol, the sensor models, the estimator and the sign
//! convention together: if any of them disagreed (an axis, a sign, a scale, a CRC), the robot
//! would fall.

use hw_bridge::emulator::{EmulatorConfig, McuEmulator};
use hw_bridge::estimator::StateEstimator;
use hw_bridge::estimator::{EstimatorConfig, ImuUpdate, TiltFilterKind};
use hw_bridge::protocol::{FrameDecoder, FrameEncoder, Message, MotorCommand};
use hw_bridge::safety::{Action, Fault, SafetyConfig, SafetyInput, SafetySupervisor};

/// LQR gain in the project convention, `V = −K·[x, ẋ, θ, θ̇]`.
const K: [f64; 4] = [-31.62278, -35.11943, 111.39915, 7.91770];

struct Run {
    max_abs_tilt_after_release_rad: f64,
    final_tilt_rad: f64,
    final_position_m: f64,
    max_abs_position_m: f64,
    tilt_rms_error_rad: f64,
    rate_rms_error_rad_s: f64,
    velocity_rms_error_m_s: f64,
    position_rms_error_m: f64,
    faults: Vec<Fault>,
    stayed_armed: bool,
    bad_frames: u64,
}

/// Holds the robot at `initial_tilt_rad` while the estimator calibrates, arms, releases, and
/// balances for `balance_s` with the host loop at `control_rate_hz`.
fn run(
    filter: TiltFilterKind,
    seed: u64,
    initial_tilt_rad: f64,
    control_rate_hz: f64,
    balance_s: f64,
) -> Run {
    let mut emulator_config = EmulatorConfig::default();
    emulator_config.plant.initial_state.tilt_rad = initial_tilt_rad;
    let mut emulator = McuEmulator::new(emulator_config, seed).unwrap();
    emulator.set_held(true);
    let estimator_config = EstimatorConfig {
        filter,
        ..EstimatorConfig::default()
    };
    let mut estimator = StateEstimator::new(estimator_config).unwrap();
    let mut safety = SafetySupervisor::new(SafetyConfig::default()).unwrap();
    let mut decoder = FrameDecoder::new();
    let mut tx = FrameEncoder::new();

    let dt_s = 1.0 / control_rate_hz;
    let mut released_at_s: Option<f64> = None;
    let mut faults = Vec::new();
    let mut stayed_armed = true;
    let mut max_abs_tilt = 0.0f64;
    let mut max_abs_x = 0.0f64;
    let (mut e_tilt2, mut e_rate2, mut e_vel2, mut e_pos2, mut n) = (0.0, 0.0, 0.0, 0.0, 0usize);
    let mut step = 0u64;
    loop {
        let t_s = step as f64 * dt_s;
        step += 1;
        if let Some(release) = released_at_s
            && t_s > release + balance_s
        {
            break;
        }
        assert!(t_s < 10.0 + balance_s, "never armed");
        let mut outputs = Vec::new();
        let bytes = emulator.advance(dt_s);
        for result in decoder.feed(&bytes) {
            match result {
                Ok(frame) => {
                    outputs.push(safety.handle(t_s, SafetyInput::FrameReceived));
                    match frame.message {
                        Message::Imu(sample) => {
                            if let ImuUpdate::Calibrated(_) = estimator.on_imu(&sample) {
                                outputs.push(safety.handle(t_s, SafetyInput::EstimatorReady(true)));
                            }
                            if let Some(tilt) = estimator.tilt() {
                                outputs.push(safety.handle(
                                    t_s,
                                    SafetyInput::TiltEstimate {
                                        tilt_rad: tilt.tilt_rad,
                                    },
                                ));
                            }
                        }
                        Message::Encoders(sample) => estimator.on_encoders(&sample),
                        Message::McuHeartbeat(status) => outputs.push(safety.handle(
                            t_s,
                            SafetyInput::McuStatus {
                                armed: status.armed,
                                faults: status.faults,
                            },
                        )),
                        _ => {}
                    }
                }
                Err(e) => outputs.push(safety.handle(t_s, SafetyInput::BadFrame(e.kind()))),
            }
        }
        if estimator.is_ready() && released_at_s.is_none() && !safety.is_armed() {
            let out = safety.handle(t_s, SafetyInput::ArmRequest);
            if out.armed {
                emulator.set_held(false);
                released_at_s = Some(t_s);
            }
            outputs.push(out);
        }
        let voltage_v = estimator.state().map_or(0.0, |s| {
            -(K[0] * s.position_m
                + K[1] * s.velocity_m_s
                + K[2] * s.tilt_rad
                + K[3] * s.tilt_rate_rad_s)
        });
        let out = safety.handle(
            t_s,
            SafetyInput::Command {
                left_v: voltage_v,
                right_v: voltage_v,
            },
        );
        let command = out.command;
        outputs.push(out);
        let mut host_bytes = Vec::new();
        for out in &outputs {
            faults.extend(out.faults.iter().map(|f| f.fault));
            for action in &out.actions {
                match action {
                    Action::Reconnect { .. } => {
                        // the "port" opens at once; its effect is seen on the next handle
                        safety.handle(t_s, SafetyInput::LinkOpened);
                    }
                    Action::SendArm => host_bytes.extend(tx.encode(&Message::Arm)),
                    Action::SendDisarm(reason) => {
                        if released_at_s.is_some() {
                            stayed_armed = false;
                        }
                        host_bytes.extend(tx.encode(&Message::Disarm {
                            reason: *reason as u8,
                        }))
                    }
                }
            }
        }
        host_bytes.extend(tx.encode(&Message::MotorCommand(MotorCommand::from_volts(
            command.left_v,
            command.right_v,
        ))));
        emulator.receive_bytes(&host_bytes);

        if let Some(release) = released_at_s {
            let truth = emulator.state();
            max_abs_tilt = max_abs_tilt.max(truth.tilt_rad.abs());
            max_abs_x = max_abs_x.max(truth.position_m.abs());
            // errors after the first second, once the transient of the release has passed
            if t_s > release + 1.0
                && let Some(est) = estimator.state()
            {
                e_tilt2 += (est.tilt_rad - truth.tilt_rad).powi(2);
                e_rate2 += (est.tilt_rate_rad_s - truth.tilt_rate_rad_s).powi(2);
                e_vel2 += (est.velocity_m_s - truth.velocity_m_s).powi(2);
                e_pos2 += (est.position_m - truth.position_m).powi(2);
                n += 1;
            }
        }
    }
    let truth = emulator.state();
    let rms = |s: f64| (s / n.max(1) as f64).sqrt();
    Run {
        max_abs_tilt_after_release_rad: max_abs_tilt,
        final_tilt_rad: truth.tilt_rad,
        final_position_m: truth.position_m,
        max_abs_position_m: max_abs_x,
        tilt_rms_error_rad: rms(e_tilt2),
        rate_rms_error_rad_s: rms(e_rate2),
        velocity_rms_error_m_s: rms(e_vel2),
        position_rms_error_m: rms(e_pos2),
        faults,
        stayed_armed: stayed_armed && emulator.is_armed(),
        bad_frames: decoder.stats().total_errors(),
    }
}

fn check(run: &Run, label: &str) {
    eprintln!(
        "{label}: max|θ| {:.4} rad, final θ {:.4} rad, final x {:.3} m, max|x| {:.3} m, \
         RMS errors θ {:.4} rad, θ̇ {:.4} rad/s, ẋ {:.4} m/s, x {:.4} m, faults {:?}",
        run.max_abs_tilt_after_release_rad,
        run.final_tilt_rad,
        run.final_position_m,
        run.max_abs_position_m,
        run.tilt_rms_error_rad,
        run.rate_rms_error_rad_s,
        run.velocity_rms_error_m_s,
        run.position_rms_error_m,
        run.faults
    );
    assert!(run.stayed_armed, "{label}: disarmed during the run");
    assert_eq!(
        run.bad_frames, 0,
        "{label}: a clean link produced bad frames"
    );
    // the release lean is the largest; the loop must not overshoot beyond twice it
    assert!(run.max_abs_tilt_after_release_rad < 0.1, "{label}: fell");
    // accelerometer bias of 0.03 m/s² on x puts the balance point ~3 mrad off
    assert!(run.final_tilt_rad.abs() < 0.02, "{label}: not settled");
    assert!(run.max_abs_position_m < 1.0, "{label}: wandered off");
    assert!(run.tilt_rms_error_rad < 0.01, "{label}: tilt estimate poor");
    for fault in &run.faults {
        assert!(
            matches!(fault, Fault::McuFault(_)),
            "{label}: unexpected fault {fault:?}"
        );
    }
}

#[test]
fn kalman_estimator_balances_the_emulated_robot_at_1_khz() {
    let run = run(TiltFilterKind::Kalman, 7, 0.05, 1000.0, 5.0);
    check(&run, "kalman 1 kHz");
}

#[test]
fn complementary_estimator_balances_the_emulated_robot_at_500_hz() {
    let run = run(TiltFilterKind::Complementary, 11, 0.05, 500.0, 5.0);
    check(&run, "complementary 500 Hz");
}

#[test]
fn balances_from_a_backward_lean_with_other_seeds() {
    for seed in [1, 2, 3] {
        let run = run(TiltFilterKind::Kalman, seed, -0.05, 1000.0, 3.0);
        check(&run, &format!("kalman seed {seed} from −0.05"));
    }
}
