//! The node's DDS side: its endpoints, publishing one plant state, draining the inputs.

use crate::outputs;
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::rosgraph_msgs::Clock;
use balancebot_msgs::sensor_msgs::{Imu, JointState};
use balancebot_msgs::{AppliedDisturbance, StateEstimate, VoltageCommand};
use plant_sim::simulator::Simulator;
use plant_sim::{PlantInput, State};
use rosnode::rt::PublishStats;
use rosnode::topics::{
    CLOCK, DISTURBANCE, IMU, JOINT_STATES, READY_LINE_PREFIX, STATE, VOLTAGE_COMMAND,
};
use rosnode::{
    LogLevel, LoopPublisher, NodeError, PublishFailures, Publisher, RosNode, Subscription, Waiter,
    drain, qos,
};
use std::io::Write as _;

/// The plant constants the published messages need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantConstants {
    pub gravity_m_s2: f64,
    pub wheel_radius_m: f64,
}

/// The running node with its publishers and subscriptions.
pub struct Shell {
    node: RosNode,
    /// Only in lockstep: in realtime the wall clock is the ROS clock, nobody publishes `clock`.
    clock: Option<Publisher<Clock>>,
    state: LoopPublisher<StateEstimate>,
    imu: LoopPublisher<Imu>,
    joint_states: LoopPublisher<JointState>,
    commands: Subscription<VoltageCommand>,
    disturbances: Subscription<AppliedDisturbance>,
    constants: PlantConstants,
    ready_printed: bool,
    publish_failures: PublishFailures,
}

impl Shell {
    /// Creates the endpoints of the topic table on `node`; `clock` only when `with_clock`.
    ///
    /// ros2-client's spinner is deliberately not started: its built-in `use_sim_time` support
    /// would create its own `/clock` topic typed `builtin_interfaces/Time` (not ROS 2's
    /// `rosgraph_msgs/msg/Clock`) in this participant beside ours; this node needs none of what
    /// it serves.
    pub fn new(
        mut node: RosNode,
        with_clock: bool,
        constants: PlantConstants,
    ) -> Result<Shell, NodeError> {
        let clock = if with_clock {
            Some(node.publisher::<Clock>(CLOCK, qos::clock_publisher())?)
        } else {
            None
        };
        Ok(Shell {
            clock,
            state: node.loop_publisher(STATE, qos::reliable())?,
            imu: node.loop_publisher(IMU, qos::sensor_data())?,
            joint_states: node.loop_publisher(JOINT_STATES, qos::sensor_data())?,
            commands: node.subscription(VOLTAGE_COMMAND, qos::reliable())?,
            disturbances: node.subscription(DISTURBANCE, qos::disturbance())?,
            node,
            constants,
            ready_printed: false,
            publish_failures: PublishFailures::default(),
        })
    }

    pub fn log(&self, level: LogLevel, message: &str) {
        self.node.log(level, message);
    }

    /// Prints the launcher's ready line once (stdout, flushed).
    pub fn announce_ready(&mut self) {
        if self.ready_printed {
            return;
        }
        self.ready_printed = true;
        let mut stdout = std::io::stdout().lock();
        let _ = writeln!(stdout, "{READY_LINE_PREFIX} {}", self.node.name());
        let _ = stdout.flush();
        self.log(
            LogLevel::Info,
            "first voltage command received: loop connected",
        );
    }

    /// Publishes `state`, then `clock` (lockstep), `imu` and `joint_states` for `state` at
    /// `stamp`; `held_input` is the input the plant is under (for the accelerometer's `ẍ`).
    pub fn publish_step(
        &mut self,
        simulator: &Simulator,
        state: &State,
        held_input: &PlantInput,
        stamp: Time,
    ) {
        self.publish_clock_and_state(state, stamp);
        self.publish_sensors(simulator, state, held_input, stamp);
    }

    /// `imu` and `joint_states` for `state` at `stamp` (see [`Shell::publish_step`]).
    pub fn publish_sensors(
        &mut self,
        simulator: &Simulator,
        state: &State,
        held_input: &PlantInput,
        stamp: Time,
    ) {
        let accel = outputs::axle_acceleration_m_s2(simulator, state, held_input);
        self.publish_sensor_messages(state, accel, stamp);
    }

    /// `imu` and `joint_states` for `state` at `stamp` with the axle acceleration `accel`
    /// already computed (the realtime loop computes it on its own thread).
    pub fn publish_sensor_messages(&mut self, state: &State, accel_m_s2: f64, stamp: Time) {
        let imu = outputs::imu(state, accel_m_s2, self.constants.gravity_m_s2, stamp);
        self.imu.publish_logged(&self.node, imu);
        let joints = outputs::joint_states(state, self.constants.wheel_radius_m, stamp);
        self.joint_states.publish_logged(&self.node, joints);
    }

    /// `state` first, then `clock` (when this node publishes it): the controller's answer to
    /// the state is the longer way back (it steps a control law), so it starts first. The
    /// order changes no data, because every answer is matched by its stamp (see the lockstep
    /// contract in `rosnode::topics`).
    pub fn publish_clock_and_state(&mut self, state: &State, stamp: Time) {
        self.state
            .publish_renewing(&mut self.node, || outputs::state_estimate(state, stamp));
        if let Some(clock) = &self.clock {
            let result = clock.publish(Clock { clock: stamp });
            self.publish_failures.check(&self.node, CLOCK, result);
        }
    }

    /// Samples not sent: full send windows (drops) and failures, over every publisher.
    pub fn publish_failures(&self) -> u64 {
        self.publish_failures.count()
            + self
                .publish_stats()
                .iter()
                .map(|s| s.dropped + s.failed)
                .sum::<u64>()
    }

    /// How each loop publisher's calls went (timed).
    pub fn publish_stats(&self) -> [PublishStats; 3] {
        [
            self.state.stats().clone(),
            self.imu.stats().clone(),
            self.joint_states.stats().clone(),
        ]
    }

    /// Times every loop publish (on by default; lockstep turns it off: no deadline to keep).
    pub fn set_publish_timing(&mut self, on: bool) {
        self.state.set_timed(on);
        self.imu.set_timed(on);
        self.joint_states.set_timed(on);
    }

    /// The node's name.
    pub fn node_name(&self) -> &str {
        self.node.name()
    }

    /// Every voltage command waiting now, oldest first; undecodable ones are logged and dropped.
    /// With a `waiter`, the subscription is left armed to wake it (unless the drain stopped at
    /// [`rosnode::MAX_SAMPLES_PER_DRAIN`]).
    pub fn take_commands(&self, waiter: Option<&Waiter>) -> Vec<VoltageCommand> {
        drain(&self.commands, VOLTAGE_COMMAND, &self.node, waiter)
    }

    /// Every disturbance waiting now, as [`Shell::take_commands`].
    pub fn take_disturbances(&self, waiter: Option<&Waiter>) -> Vec<AppliedDisturbance> {
        drain(&self.disturbances, DISTURBANCE, &self.node, waiter)
    }
}

/// True when the numeric fields of `disturbance` are all finite (those that reach the plant
/// and those it records).
pub fn disturbance_is_finite(disturbance: &AppliedDisturbance) -> bool {
    [
        disturbance.body_force,
        disturbance.pitch_torque,
        disturbance.voltage,
        disturbance.value,
        disturbance.position_offset,
    ]
    .iter()
    .all(|v| v.is_finite())
}
