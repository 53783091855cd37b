//! What the node publishes about a plant state: the state itself, an ideal IMU and wheel joints.
//!
//! Pure functions of the state, so the conversions are tested without DDS.

use balancebot_msgs::StateEstimate;
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::geometry_msgs::{Quaternion, Vector3};
use balancebot_msgs::sensor_msgs::{COVARIANCE_NOT_PROVIDED, Imu, JointState};
use balancebot_msgs::std_msgs::Header;
use plant_sim::simulator::Simulator;
use plant_sim::{PlantInput, State};
use rosnode::topics;

pub use rosnode::topics::{IMU_FRAME, STATE_FRAME};

/// The ground-truth `state` message.
pub fn state_estimate(state: &State, stamp: Time) -> StateEstimate {
    topics::state_message(
        stamp,
        state.position_m,
        state.velocity_m_s,
        state.tilt_rad,
        state.tilt_rate_rad_s,
    )
}

/// The axle acceleration `ẍ` (m/s²) the plant derivative gives at `state` under `input`.
pub fn axle_acceleration_m_s2(simulator: &Simulator, state: &State, input: &PlantInput) -> f64 {
    simulator.plant().derivative(&state.to_vector(), input)[1]
}

/// An ideal IMU on the body at the axle: orientation = the pitch (REP-103, rotation about +y),
/// angular velocity = the tilt rate about y, and the accelerometer's specific force
/// `R(θ)ᵀ·(ẍ, 0, g)`: the axle's acceleration minus gravity, seen in the tilted body frame.
/// (The centripetal and tangential terms of a sensor above the axle are left out.)
pub fn imu(state: &State, axle_acceleration_m_s2: f64, gravity_m_s2: f64, stamp: Time) -> Imu {
    let (sin_tilt, cos_tilt) = state.tilt_rad.sin_cos();
    let accel = axle_acceleration_m_s2;
    Imu {
        header: Header::new(stamp, IMU_FRAME),
        orientation: Quaternion::from_pitch(state.tilt_rad),
        orientation_covariance: COVARIANCE_NOT_PROVIDED,
        angular_velocity: Vector3 {
            x: 0.0,
            y: state.tilt_rate_rad_s,
            z: 0.0,
        },
        angular_velocity_covariance: COVARIANCE_NOT_PROVIDED,
        linear_acceleration: Vector3 {
            x: cos_tilt * accel - sin_tilt * gravity_m_s2,
            y: 0.0,
            z: sin_tilt * accel + cos_tilt * gravity_m_s2,
        },
        linear_acceleration_covariance: COVARIANCE_NOT_PROVIDED,
    }
}

/// Both wheels' joint states ([`topics::wheel_joint_states`]).
pub fn joint_states(state: &State, wheel_radius_m: f64, stamp: Time) -> JointState {
    topics::wheel_joint_states(stamp, state.position_m, state.velocity_m_s, wheel_radius_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = 9.81;

    fn stamp() -> Time {
        Time {
            sec: 1,
            nanosec: 500,
        }
    }

    #[test]
    fn upright_at_rest_reads_plus_g_on_z() {
        let imu = imu(&State::UPRIGHT, 0.0, G, stamp());
        assert_eq!(imu.header.frame_id, "imu_link");
        assert_eq!(imu.header.stamp, stamp());
        assert_eq!(imu.orientation, Quaternion::default());
        let a = imu.linear_acceleration;
        assert_eq!((a.x, a.y, a.z), (0.0, 0.0, G));
        assert_eq!(imu.orientation_covariance[0], -1.0);
        assert_eq!(imu.angular_velocity_covariance[0], -1.0);
        assert_eq!(imu.linear_acceleration_covariance[0], -1.0);
    }

    #[test]
    fn forward_lean_tips_gravity_onto_minus_x_and_keeps_its_magnitude() {
        let state = State {
            tilt_rad: 0.3,
            tilt_rate_rad_s: -0.7,
            ..State::UPRIGHT
        };
        let imu = imu(&state, 2.0, G, stamp());
        // REP-103 pitch: positive about +y, so the quaternion's y is +sin(θ/2).
        assert!((imu.orientation.y - 0.15f64.sin()).abs() < 1e-15);
        assert!((imu.orientation.w - 0.15f64.cos()).abs() < 1e-15);
        assert_eq!(imu.angular_velocity.y, -0.7);
        let a = imu.linear_acceleration;
        assert!((a.x - (0.3f64.cos() * 2.0 - 0.3f64.sin() * G)).abs() < 1e-12);
        assert!((a.z - (0.3f64.sin() * 2.0 + 0.3f64.cos() * G)).abs() < 1e-12);
        // A rotation keeps the specific force's magnitude |(ẍ, 0, g)|.
        let magnitude = (a.x * a.x + a.y * a.y + a.z * a.z).sqrt();
        assert!((magnitude - (4.0 + G * G).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn upright_and_accelerating_reads_the_acceleration_on_x() {
        let a = imu(&State::UPRIGHT, 1.5, G, stamp()).linear_acceleration;
        assert_eq!((a.x, a.z), (1.5, G));
    }

    #[test]
    fn wheel_joints_turn_by_distance_over_radius() {
        let state = State {
            position_m: 0.5,
            velocity_m_s: -0.25,
            ..State::UPRIGHT
        };
        let joints = joint_states(&state, 0.05, stamp());
        assert_eq!(joints.name, ["left_wheel_joint", "right_wheel_joint"]);
        assert_eq!(joints.position, [10.0, 10.0]);
        assert_eq!(joints.velocity, [-5.0, -5.0]);
        assert!(joints.effort.is_empty());
        assert_eq!(joints.header.stamp, stamp());
    }

    #[test]
    fn state_message_copies_the_state() {
        let state = State {
            position_m: 1.0,
            velocity_m_s: 2.0,
            tilt_rad: 3.0,
            tilt_rate_rad_s: 4.0,
        };
        let message = state_estimate(&state, stamp());
        assert_eq!(
            (
                message.position,
                message.velocity,
                message.tilt,
                message.tilt_rate
            ),
            (1.0, 2.0, 3.0, 4.0)
        );
        assert_eq!(message.header.stamp, stamp());
    }

    #[test]
    fn axle_acceleration_comes_from_the_plant_derivative() {
        let simulator = Simulator::from_config(&Default::default()).unwrap();
        let input = PlantInput {
            voltage_v: 1.0,
            ..PlantInput::default()
        };
        let state = simulator.state();
        let expected = simulator.plant().derivative(&state.to_vector(), &input)[1];
        assert_eq!(axle_acceleration_m_s2(&simulator, &state, &input), expected);
        assert!(expected > 0.0, "positive voltage drives forward");
    }
}
