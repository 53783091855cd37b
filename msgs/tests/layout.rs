//! CDR layouts of the message types: hand-computed bytes, sizes, round trips, malformed input.

use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::geometry_msgs::{Quaternion, Vector3};
use balancebot_msgs::rcl_interfaces::Log;
use balancebot_msgs::rosgraph_msgs::Clock;
use balancebot_msgs::sensor_msgs::{Imu, JointState};
use balancebot_msgs::std_msgs::Header;
use balancebot_msgs::std_srvs::{Trigger, TriggerRequest, TriggerResponse};
use balancebot_msgs::*;
use serde::{Serialize, de::DeserializeOwned};
use std::fmt::Debug;

fn round_trip<T: Serialize + DeserializeOwned + PartialEq + Debug>(value: T) -> Vec<u8> {
    let bytes = cdr::encode(&value).unwrap();
    assert_eq!(bytes[..4], cdr::CDR_LE_HEADER);
    assert_eq!(cdr::decode::<T>(&bytes).unwrap(), value);
    bytes
}

fn header(frame_id: &str) -> Header {
    Header::new(Time { sec: 1, nanosec: 2 }, frame_id)
}

#[test]
fn state_estimate_matches_the_hand_computed_layout() {
    let state = StateEstimate {
        header: header("ab"),
        position: 1.0,
        velocity: -2.0,
        tilt: 0.5,
        tilt_rate: 0.25,
    };
    let mut expected = vec![0x00, 0x01, 0x00, 0x00];
    expected.extend(1i32.to_le_bytes()); // stamp.sec
    expected.extend(2u32.to_le_bytes()); // stamp.nanosec
    expected.extend(3u32.to_le_bytes()); // frame_id length, NUL included
    expected.extend(b"ab\0");
    expected.push(0); // pads to 16, the float64 alignment (counted from the body's start)
    for value in [1.0f64, -2.0, 0.5, 0.25] {
        expected.extend(value.to_le_bytes());
    }
    assert_eq!(round_trip(state), expected);
}

#[test]
fn voltage_command_ends_with_a_one_byte_bool() {
    let command = VoltageCommand {
        header: header(""),
        voltage: 3.5,
        saturated: true,
    };
    let bytes = round_trip(command);
    // Body: sec, nanosec, length 1, NUL (13 bytes) padded to 16, then the f64 and the bool.
    assert_eq!(bytes.len(), 4 + 16 + 8 + 1);
    assert_eq!(bytes.last(), Some(&1));
}

#[test]
fn imu_has_fixed_covariance_arrays_without_length_prefix() {
    let imu = Imu {
        header: header("imu"),
        orientation: Quaternion::from_pitch(0.2),
        orientation_covariance: [0.1; 9],
        angular_velocity: Vector3 {
            x: 0.0,
            y: 1.5,
            z: 0.0,
        },
        angular_velocity_covariance: [0.2; 9],
        linear_acceleration: Vector3 {
            x: 0.3,
            y: 0.0,
            z: 9.81,
        },
        linear_acceleration_covariance: sensor_msgs::COVARIANCE_NOT_PROVIDED,
    };
    let bytes = round_trip(imu);
    // header 16, quaternion 32, 9 doubles 72, vector 24, 72, 24, 72 = 312 body bytes.
    assert_eq!(bytes.len(), 4 + 312);
    assert_eq!(bytes[4 + 16 + 32..4 + 16 + 40], 0.1f64.to_le_bytes());
}

#[test]
fn every_type_round_trips() {
    round_trip(Time {
        sec: -3,
        nanosec: 999_999_999,
    });
    round_trip(Clock {
        clock: Time {
            sec: 12,
            nanosec: 5,
        },
    });
    round_trip(JointState {
        header: header("base"),
        name: vec!["left_wheel".into(), "right_wheel".into()],
        position: vec![0.1, 0.2],
        velocity: vec![1.0, 2.0],
        effort: vec![],
    });
    round_trip(Log {
        stamp: Time { sec: 1, nanosec: 0 },
        level: Log::WARN,
        name: "controller".into(),
        msg: "tilt limit".into(),
        file: "main.rs".into(),
        function: "step".into(),
        line: 42,
    });
    round_trip(TriggerRequest::default());
    round_trip(TriggerResponse {
        success: true,
        message: "ok".into(),
    });
    round_trip(AppliedDisturbance {
        header: header("base_link"),
        profile: "paper-impulse".into(),
        injection: "body-force".into(),
        value: 1.05,
        body_force: 1.05,
        pitch_torque: 0.0,
        voltage: 0.0,
        position_offset: 0.0,
    });
    round_trip(ControllerStatus {
        header: header("base_link"),
        strategy: "flc".into(),
        active: true,
        cutoff_reason: String::new(),
        saturated: false,
        voltage: -1.5,
        sliding_surface: 0.0,
        fuzzy_activations: vec![0.0, 0.25, 0.75],
        tilt_reference: 0.01,
        loop_period: 0.001,
        compute_time: 2e-6,
        rejected_inputs: 3,
        last_rejection: "non-finite tilt".into(),
        diagnostic_names: vec!["mpc_solves".into(), "mpc_fallbacks".into()],
        diagnostic_values: vec![12.0, 1.0],
    });
    round_trip(SetStrategyRequest {
        strategy: "lqr".into(),
    });
    round_trip(SetStrategyResponse {
        success: false,
        message: "unknown".into(),
    });
}

#[test]
fn nan_sliding_surface_survives() {
    let status = ControllerStatus {
        sliding_surface: f64::NAN,
        ..Default::default()
    };
    let decoded: ControllerStatus = cdr::decode(&cdr::encode(&status).unwrap()).unwrap();
    assert!(decoded.sliding_surface.is_nan());
}

#[test]
fn big_endian_samples_decode_too() {
    let mut sample = cdr::CDR_BE_HEADER.to_vec();
    sample.extend(7i32.to_be_bytes());
    sample.extend(8u32.to_be_bytes());
    assert_eq!(
        cdr::decode::<Time>(&sample).unwrap(),
        Time { sec: 7, nanosec: 8 }
    );
}

#[test]
fn malformed_samples_are_errors_not_panics() {
    let good = cdr::encode(&StateEstimate::default()).unwrap();
    for cut in 0..good.len() {
        assert!(
            cdr::decode::<StateEstimate>(&good[..cut]).is_err(),
            "cut at {cut}"
        );
    }
    let mut xcdr2 = good.clone();
    xcdr2[1] = 0x07;
    assert!(
        cdr::decode::<StateEstimate>(&xcdr2)
            .unwrap_err()
            .to_string()
            .contains("XCDR2")
    );
    let mut huge_string = good;
    huge_string[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(cdr::decode::<StateEstimate>(&huge_string).is_err());
}

#[test]
fn type_names_follow_ros_conventions() {
    assert_eq!(Imu::TYPE_NAME, "sensor_msgs/msg/Imu");
    assert_eq!(Imu::DDS_TYPE_NAME, "sensor_msgs::msg::dds_::Imu_");
    // ros2-client's own spelling exists only with the `dds` feature
    #[cfg(feature = "dds")]
    assert_eq!(Imu::message_type_name().dds_msg_type(), Imu::DDS_TYPE_NAME);
    assert_eq!(Clock::TYPE_NAME, "rosgraph_msgs/msg/Clock");
    assert_eq!(Trigger::TYPE_NAME, "std_srvs/srv/Trigger");
    assert_eq!(SetStrategy::TYPE_NAME, "balancebot_msgs/srv/SetStrategy");
    assert_eq!(
        SetStrategy::DDS_REQUEST_TYPE_NAME,
        "balancebot_msgs::srv::dds_::SetStrategy_Request_"
    );
}

#[test]
fn time_conversions_are_exact_and_checked() {
    assert_eq!(
        Time::from_nanos(-1),
        Some(Time {
            sec: -1,
            nanosec: 999_999_999
        })
    );
    assert_eq!(
        Time::from_secs_f64(1.5),
        Some(Time {
            sec: 1,
            nanosec: 500_000_000
        })
    );
    assert_eq!(Time::from_secs_f64(f64::NAN), None);
    assert_eq!(Time::from_secs_f64(1e12), None);
    assert_eq!(Time { sec: 2, nanosec: 3 }.as_nanos(), 2_000_000_003);
}
