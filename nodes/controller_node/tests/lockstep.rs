//! The real `controller` binary in lockstep over loopback DDS: each new state stamp answered
//! once with the in-process controller's voltage (bit-equal), a repeated stamp answered from the
//! cache, SetStrategy switching the strategy, SIGTERM ending it with exit 0.

use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::std_msgs::Header;
use balancebot_msgs::{
    ControllerStatus, SetStrategy, SetStrategyRequest, SetStrategyResponse, StateEstimate,
    VoltageCommand,
};
use controller::config::ControllerConfig;
use controller_node::run_config::RunConfig;
use params::ParameterSet;
use rosnode::{Client, DdsConfig, NodeSetup, RosArgs, RosNode, ServiceFraming, qos, topics};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const PRESET: &str = include_str!("../../../config/presets/nonlinear-12v.yaml");
const RESEND: Duration = Duration::from_millis(100);
const TIMEOUT: Duration = Duration::from_secs(60);

struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn domain() -> u16 {
    (100 + (std::process::id() * 3 + 1) % 120) as u16
}

fn state(k: u32) -> StateEstimate {
    let k_f = f64::from(k);
    StateEstimate {
        header: Header::new(
            Time {
                sec: 0,
                nanosec: k * 1_000_000,
            },
            "base_link",
        ),
        position: 0.01 * k_f,
        velocity: -0.02 * k_f,
        tilt: 0.05 - 0.003 * k_f,
        tilt_rate: 0.1 * k_f.sin(),
    }
}

struct Harness {
    node: RosNode,
    states: rosnode::Publisher<StateEstimate>,
    commands: rosnode::Subscription<VoltageCommand>,
    status: rosnode::Subscription<ControllerStatus>,
    set_strategy: Client<SetStrategyRequest, SetStrategyResponse>,
    /// Every command received, in order.
    received: Vec<VoltageCommand>,
    latest_status: Vec<ControllerStatus>,
}

impl Harness {
    fn drain(&mut self) {
        while let Ok(Some(command)) = rosnode::receive(&self.commands, Duration::ZERO) {
            self.received.push(command);
        }
        while let Ok(Some(status)) = rosnode::receive(&self.status, Duration::ZERO) {
            self.latest_status.push(status);
        }
    }

    /// Sends `message` (re-sent like a lockstep plant) until its stamp is answered.
    fn answer(&mut self, message: &StateEstimate) -> VoltageCommand {
        let deadline = Instant::now() + TIMEOUT;
        while Instant::now() < deadline {
            self.states.publish(message.clone()).expect("publish state");
            let sent = Instant::now();
            while sent.elapsed() < RESEND {
                match rosnode::receive(&self.commands, Duration::from_millis(5)) {
                    Ok(Some(command)) => {
                        self.received.push(command.clone());
                        if command.header.stamp == message.header.stamp {
                            return command;
                        }
                    }
                    Ok(None) => {}
                    Err(e) => panic!("malformed command: {e:?}"),
                }
            }
        }
        panic!(
            "no command for stamp {:?} within {TIMEOUT:?}",
            message.header.stamp
        );
    }

    fn call_set_strategy(&mut self, strategy: &str) -> SetStrategyResponse {
        let deadline = Instant::now() + TIMEOUT;
        while Instant::now() < deadline {
            // Re-sent until answered: a request written before the service matched is lost.
            self.set_strategy
                .send_request(SetStrategyRequest {
                    strategy: strategy.to_string(),
                })
                .expect("send request");
            let sent = Instant::now();
            while sent.elapsed() < Duration::from_secs(1) {
                if let Ok(Some((_id, response))) = self.set_strategy.receive_response() {
                    return response;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        panic!("no SetStrategy response within {TIMEOUT:?}");
    }
}

fn preset_config() -> ControllerConfig {
    let mut set = ParameterSet::new();
    set.load_str(PRESET, "preset").unwrap();
    ControllerConfig::read(&set, "controller", &["run"]).unwrap()
}

#[test]
fn lockstep_answers_each_stamp_once_with_the_in_process_voltage() {
    let domain = domain();
    let child = Command::new(env!("CARGO_BIN_EXE_controller"))
        .args([
            "--ros-args",
            "-p",
            "run.time_mode:=lockstep",
            "-p",
            "run.status_period_s:=0.001",
            "-p",
            "strategy:=lqr",
        ])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env_remove("RMW_IMPLEMENTATION")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start the controller");
    let mut child = KillOnDrop(child);

    let setup = NodeSetup {
        name: "lockstep_test".into(),
        namespace: "/".into(),
        dds: DdsConfig::localhost(domain),
        service_framing: ServiceFraming::Enhanced,
        parameters: ParameterSet::new(),
    };
    let mut node = RosNode::new(setup, &RosArgs::default()).expect("test node");
    let states = node
        .publisher::<StateEstimate>(topics::STATE, qos::reliable())
        .unwrap();
    let commands = node
        .subscription::<VoltageCommand>(topics::VOLTAGE_COMMAND, qos::reliable())
        .unwrap();
    let status = node
        .subscription::<ControllerStatus>(topics::CONTROLLER_STATUS, qos::status())
        .unwrap();
    let set_strategy = node.client::<SetStrategy>(topics::SET_STRATEGY).unwrap();
    let mut harness = Harness {
        node,
        states,
        commands,
        status,
        set_strategy,
        received: Vec::new(),
        latest_status: Vec::new(),
    };

    // The in-process reference: the same controller on the same sequence.
    let config = preset_config();
    let model = RunConfig::default().design_model().unwrap();
    let mut reference = config.build(config.strategy, &model).unwrap();
    let period_s = config.control_period_s;
    let expected = |reference: &mut Box<dyn controller::Controller>, k: u32| {
        let s = state(k);
        reference
            .update(
                &plant_sim::State {
                    position_m: s.position,
                    velocity_m_s: s.velocity,
                    tilt_rad: s.tilt,
                    tilt_rate_rad_s: s.tilt_rate,
                },
                period_s,
            )
            .voltage_v
    };

    for k in 1..=5 {
        let command = harness.answer(&state(k));
        let want = expected(&mut reference, k);
        assert_eq!(
            command.voltage.to_bits(),
            want.to_bits(),
            "stamp {k}: {} V over DDS, {want} V in process",
            command.voltage
        );
    }
    // A re-sent stamp: the cached answer, and the controller not advanced (stamp 6 below
    // still matches the reference, which saw 1..=5 once each).
    let cached = harness.received.last().cloned().unwrap();
    harness.states.publish(state(5)).unwrap();
    let again = harness.answer(&state(5));
    assert_eq!(again, cached);
    let command = harness.answer(&state(6));
    assert_eq!(
        command.voltage.to_bits(),
        expected(&mut reference, 6).to_bits()
    );
    // Every answer to one stamp is the same command.
    harness.drain();
    for received in &harness.received {
        let first = harness
            .received
            .iter()
            .find(|c| c.header.stamp == received.header.stamp)
            .unwrap();
        assert_eq!(received, first);
    }

    let refused = harness.call_set_strategy("pid");
    assert!(!refused.success);
    assert!(
        refused.message.contains("pd, lqr, smc, flc"),
        "{}",
        refused.message
    );
    let switched = harness.call_set_strategy("smc");
    assert!(switched.success, "{}", switched.message);
    let command = harness.answer(&state(7));
    // Bumpless: the command at the switch equals the last one.
    assert_eq!(
        command.voltage,
        harness
            .received
            .iter()
            .rev()
            .find(|c| c.header.stamp == state(6).header.stamp)
            .unwrap()
            .voltage
    );
    let deadline = Instant::now() + TIMEOUT;
    let status = loop {
        harness.drain();
        if let Some(status) = harness
            .latest_status
            .iter()
            .find(|s| s.header.stamp == state(7).header.stamp)
        {
            break status.clone();
        }
        assert!(Instant::now() < deadline, "no status for stamp 7");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(status.strategy, "smc");
    assert!(status.active);
    assert!(status.sliding_surface.is_finite());
    // The refused "pid" (once, or more if its request had to be re-sent).
    assert!(status.rejected_inputs >= 1, "{}", status.last_rejection);
    drop(harness.node);

    // SIGTERM: a clean exit 0.
    let pid = child.0.id().to_string();
    let killed = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(killed.success());
    let deadline = Instant::now() + Duration::from_secs(20);
    let exit = loop {
        if let Some(exit) = child.0.try_wait().unwrap() {
            break exit;
        }
        assert!(
            Instant::now() < deadline,
            "controller did not stop on SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(exit.success(), "exit status {exit:?}");
}
