//! Safety state machine: arming near upright, watchdogs, tilt cutoff, limits, reconnect backoff.

use hw_bridge::protocol::{DisarmReason, FrameErrorKind, McuFaults};
use hw_bridge::safety::*;

fn ready(t: f64) -> SafetySupervisor {
    let mut s = SafetySupervisor::new(SafetyConfig::default()).unwrap();
    let out = s.handle(t, SafetyInput::Tick);
    assert!(matches!(
        out.actions[..],
        [Action::Reconnect { attempt: 1 }]
    ));
    s.handle(t, SafetyInput::LinkOpened);
    s.handle(t, SafetyInput::FrameReceived);
    s.handle(t, SafetyInput::EstimatorReady(true));
    s.handle(t, SafetyInput::TiltEstimate { tilt_rad: 0.02 });
    s
}

/// A frame and the tilt estimate it gave; the outputs' faults and actions merged.
fn feed(s: &mut SafetySupervisor, t: f64, tilt: f64) -> SafetyOutput {
    let first = s.handle(t, SafetyInput::FrameReceived);
    let mut out = s.handle(t, SafetyInput::TiltEstimate { tilt_rad: tilt });
    out.faults.splice(0..0, first.faults);
    out.actions.splice(0..0, first.actions);
    out
}

fn faults(out: &SafetyOutput) -> Vec<Fault> {
    out.faults.iter().map(|f| f.fault).collect()
}

#[test]
fn disarmed_until_an_arm_request_near_upright() {
    let mut s = ready(0.0);
    let out = s.handle(
        0.001,
        SafetyInput::Command {
            left_v: 3.0,
            right_v: 3.0,
        },
    );
    assert_eq!(
        out.command,
        WheelVoltages::default(),
        "disarmed must send zero"
    );
    feed(&mut s, 0.002, 0.3);
    let out = s.handle(0.002, SafetyInput::ArmRequest);
    assert!(!out.armed);
    assert!(matches!(
        faults(&out)[..],
        [Fault::ArmRefused(ArmRefusal::NotUpright { .. })]
    ));
    feed(&mut s, 0.003, 0.05);
    let out = s.handle(0.003, SafetyInput::ArmRequest);
    assert!(out.armed);
    assert_eq!(out.actions, vec![Action::SendArm]);
    // the command from before the arm does not drive the motors
    assert_eq!(out.command, WheelVoltages::default());
    let out = s.handle(
        0.004,
        SafetyInput::Command {
            left_v: 3.0,
            right_v: 2.0,
        },
    );
    assert_eq!(
        out.command,
        WheelVoltages {
            left_v: 3.0,
            right_v: 2.0
        }
    );
}

#[test]
fn arm_refused_without_link_or_calibration() {
    let mut s = SafetySupervisor::new(SafetyConfig::default()).unwrap();
    let out = s.handle(0.0, SafetyInput::ArmRequest);
    assert!(matches!(
        faults(&out)[..],
        [Fault::ArmRefused(ArmRefusal::LinkDown)]
    ));
    s.handle(0.0, SafetyInput::LinkOpened);
    s.handle(0.0, SafetyInput::FrameReceived);
    let out = s.handle(0.0, SafetyInput::ArmRequest);
    assert!(matches!(
        faults(&out)[..],
        [Fault::ArmRefused(ArmRefusal::NotCalibrated)]
    ));
    s.handle(0.0, SafetyInput::EstimatorReady(true));
    let out = s.handle(0.0, SafetyInput::ArmRequest);
    assert!(matches!(
        faults(&out)[..],
        [Fault::ArmRefused(ArmRefusal::NoTiltEstimate)]
    ));
    s.handle(
        0.0,
        SafetyInput::McuStatus {
            armed: false,
            faults: McuFaults::MOTOR_DRIVER,
        },
    );
    s.handle(0.0, SafetyInput::TiltEstimate { tilt_rad: 0.0 });
    let out = s.handle(0.0, SafetyInput::ArmRequest);
    assert!(matches!(
        faults(&out)[..],
        [Fault::ArmRefused(ArmRefusal::McuFault(_))]
    ));
}

#[test]
fn tilt_cutoff_disarms_and_needs_a_new_arm() {
    let mut s = ready(0.0);
    s.handle(0.0, SafetyInput::ArmRequest);
    s.handle(
        0.001,
        SafetyInput::Command {
            left_v: 1.0,
            right_v: 1.0,
        },
    );
    let out = feed(&mut s, 0.002, 0.7);
    assert!(!out.armed);
    assert_eq!(
        out.actions,
        vec![Action::SendDisarm(DisarmReason::TiltCutoff)]
    );
    assert!(matches!(faults(&out)[..], [Fault::TiltCutoff { .. }]));
    // back upright: still disarmed until asked
    feed(&mut s, 0.003, 0.0);
    let out = s.handle(
        0.003,
        SafetyInput::Command {
            left_v: 1.0,
            right_v: 1.0,
        },
    );
    assert!(!out.armed);
    assert_eq!(out.command, WheelVoltages::default());
    // a NaN tilt counts as beyond the cutoff
    s.handle(0.004, SafetyInput::ArmRequest);
    let out = feed(&mut s, 0.005, f64::NAN);
    assert!(!out.armed);
}

#[test]
fn command_watchdog_zeroes_and_reports_once() {
    let mut s = ready(0.0);
    s.handle(0.0, SafetyInput::ArmRequest);
    s.handle(
        0.001,
        SafetyInput::Command {
            left_v: 2.0,
            right_v: 2.0,
        },
    );
    let mut reports = 0;
    let mut t = 0.001;
    while t < 0.2 {
        t += 0.001;
        let out = feed(&mut s, t, 0.0);
        reports += faults(&out)
            .iter()
            .filter(|f| **f == Fault::CommandTimeout)
            .count();
        if t > 0.052 {
            assert_eq!(out.command, WheelVoltages::default(), "t = {t}");
            assert!(out.armed, "a command timeout zeroes, it does not disarm");
        } else if t < 0.05 {
            assert_eq!(out.command.left_v, 2.0);
        }
    }
    assert_eq!(reports, 1);
    let out = s.handle(
        t,
        SafetyInput::Command {
            left_v: 1.0,
            right_v: 1.0,
        },
    );
    assert_eq!(out.command.left_v, 1.0);
}

#[test]
fn voltage_limit_and_non_finite_commands() {
    let mut s = ready(0.0);
    s.handle(0.0, SafetyInput::ArmRequest);
    let out = s.handle(
        0.001,
        SafetyInput::Command {
            left_v: 20.0,
            right_v: -30.0,
        },
    );
    assert_eq!(
        out.command,
        WheelVoltages {
            left_v: 12.0,
            right_v: -12.0
        }
    );
    assert!(
        matches!(faults(&out)[..], [Fault::VoltageLimited { requested_v }] if requested_v == -30.0)
    );
    let out = s.handle(
        0.002,
        SafetyInput::Command {
            left_v: 20.0,
            right_v: 0.0,
        },
    );
    assert!(faults(&out).is_empty(), "reported at the onset only");
    let out = s.handle(
        0.003,
        SafetyInput::Command {
            left_v: f64::NAN,
            right_v: 1.0,
        },
    );
    assert_eq!(out.command, WheelVoltages::default());
    assert_eq!(faults(&out), vec![Fault::NonFiniteCommand]);
}

#[test]
fn link_watchdog_disarms_and_reconnects_with_backoff() {
    let mut s = ready(0.0);
    s.handle(0.0, SafetyInput::ArmRequest);
    // bad frames do not keep the link alive
    let mut t = 0.0;
    let mut out = SafetyOutput::default();
    while t < 0.105 {
        t += 0.001;
        out = s.handle(t, SafetyInput::BadFrame(FrameErrorKind::BadCrc));
        if !out.armed {
            break;
        }
        // the estimate stays fresh (as if from a buffered sample) so only the link can time out
        out = s.handle(t, SafetyInput::TiltEstimate { tilt_rad: 0.0 });
        if !out.armed {
            break;
        }
    }
    assert!(!out.armed);
    assert!(faults(&out).contains(&Fault::LinkTimeout));
    assert!(
        out.actions
            .contains(&Action::SendDisarm(DisarmReason::LinkLost))
    );
    // reconnect attempts: 0.1 s after the loss, then doubling while the port stays silent
    let mut attempts = Vec::new();
    while t < 4.0 {
        t += 0.001;
        let out = s.handle(t, SafetyInput::Tick);
        for a in out.actions {
            if let Action::Reconnect { attempt } = a {
                attempts.push((attempt, t));
            }
        }
    }
    let gaps: Vec<f64> = attempts.windows(2).map(|w| w[1].1 - w[0].1).collect();
    // each gap = link timeout (0.1 s) waiting for a frame + the backoff (0.2, 0.4, 0.8, …)
    assert!(attempts.len() >= 4, "{attempts:?}");
    for (i, gap) in gaps.iter().enumerate() {
        let expected = 0.1 + 0.1 * 2f64.powi(i as i32 + 1);
        assert!(
            (gap - expected).abs() < 0.003,
            "gap {i}: {gap} vs {expected}"
        );
    }
    // a frame brings the link back; arming needs a new request
    s.handle(t, SafetyInput::FrameReceived);
    assert!(matches!(s.link(), LinkState::Up { .. }));
    assert!(!s.is_armed());
}

#[test]
fn stale_estimate_and_mcu_faults_disarm() {
    let mut s = ready(0.0);
    s.handle(0.0, SafetyInput::ArmRequest);
    // frames keep coming but no tilt estimate: disarm after 50 ms
    let out = s.handle(0.06, SafetyInput::FrameReceived);
    assert!(!out.armed);
    assert!(faults(&out).contains(&Fault::EstimateStale));

    let mut s = ready(0.0);
    s.handle(0.0, SafetyInput::ArmRequest);
    let out = s.handle(
        0.01,
        SafetyInput::McuStatus {
            armed: true,
            faults: McuFaults::TX_OVERRUN,
        },
    );
    assert!(out.armed, "an overrun is reported, not disarming");
    assert_eq!(faults(&out), vec![Fault::McuFault(McuFaults::TX_OVERRUN)]);
    let out = s.handle(
        0.02,
        SafetyInput::McuStatus {
            armed: true,
            faults: McuFaults::UNDERVOLTAGE,
        },
    );
    assert!(!out.armed);

    let mut s = ready(0.0);
    s.handle(0.0, SafetyInput::ArmRequest);
    for i in 1..=30 {
        feed(&mut s, f64::from(i) * 0.01, 0.0);
        if i == 10 {
            let out = s.handle(
                0.1,
                SafetyInput::McuStatus {
                    armed: false,
                    faults: McuFaults::NONE,
                },
            );
            assert!(out.armed, "the MCU may lag the arm by the grace period");
        }
    }
    let out = s.handle(
        0.3,
        SafetyInput::McuStatus {
            armed: false,
            faults: McuFaults::NONE,
        },
    );
    assert!(!out.armed);
    assert!(faults(&out).contains(&Fault::McuDisarmed));
}

#[test]
fn invalid_config_is_rejected() {
    let config = SafetyConfig {
        arm_max_tilt_rad: 0.7,
        ..SafetyConfig::default()
    };
    assert!(SafetySupervisor::new(config).is_err());
}
