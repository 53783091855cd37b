//! The controller node's DDS shell: parameters, endpoints, and the lockstep and realtime loops
//! around [`ControlLoop`].

use crate::control_loop::{ControlLoop, Hold};
use crate::ros_params::{ParameterEvent, ParameterGate, declared_parameters};
use crate::run_config::{RunConfig, TimeMode};
use crate::safety_gate::stale_reason;
use crate::switching::SwitchingController;
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::std_msgs::Header;
use balancebot_msgs::{
    AppliedDisturbance, ControllerStatus, SetStrategy, SetStrategyRequest, SetStrategyResponse,
    StateEstimate, VoltageCommand,
};
use controller::config::{ControllerConfig, Strategy};
use plant_sim::State;
use ros2_client::{Node, NodeName, NodeOptions, ParameterValue};
use rosnode::{
    LogLevel, NodeSetup, Publisher, RosArgs, RosNode, Server, Subscription, qos, topics,
};
use std::collections::BTreeMap;
use std::io::Write as _;
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

pub const NODE_NAME: &str = "controller";

/// The base configuration before `--params-file` and `-p`: the preset for the Table-1 plant,
/// so the node runs without any file. Only its `controller` section is read.
const BUILTIN_PARAMETERS: &str = include_str!("../../../config/presets/nonlinear-12v.yaml");

/// How long one wait for a state blocks, so services and parameters stay served (lockstep).
const LOCKSTEP_POLL: Duration = Duration::from_millis(5);

/// Everything the loops read and write.
struct Io {
    node: RosNode,
    parameter_node: Node,
    parameter_events: Receiver<ParameterEvent>,
    states: Subscription<StateEstimate>,
    disturbances: Subscription<AppliedDisturbance>,
    commands: Publisher<VoltageCommand>,
    status: Publisher<ControllerStatus>,
    set_strategy: Server<SetStrategyRequest, SetStrategyResponse>,
    control: ControlLoop,
    run: RunConfig,
    period_s: f64,
    stop: rosnode::StopFlag,
    ready: bool,
}

/// Runs the node until SIGINT/SIGTERM. `Ok(false)`: `--help` or `--version` was printed.
pub fn run() -> Result<bool, String> {
    let (own_args, ros_args) = RosArgs::from_env().map_err(|e| e.to_string())?;
    if !crate::cli::parse(&own_args)? {
        return Ok(false);
    }
    let stop = rosnode::stop_flag().map_err(|e| format!("signal handlers: {e}"))?;
    let mut setup = NodeSetup::from_env(NODE_NAME).map_err(|e| e.to_string())?;
    // Built-in defaults under any parameter file, as ROS 2 declared defaults are: the presets
    // set the same keys (a test checks), so a file that names a preset replaces them all.
    setup
        .parameters
        .load_str(
            BUILTIN_PARAMETERS,
            "config/presets/nonlinear-12v.yaml (built in)",
        )
        .map_err(|e| e.to_string())?;
    let mut node = RosNode::new(setup, &ros_args).map_err(|e| e.to_string())?;
    let run: RunConfig = node.read_params("run").map_err(|e| e.to_string())?;
    let config: ControllerConfig = node
        .parameters()
        .read_excluding(node.name(), "", &["run"])
        .map_err(|e| e.to_string())?;
    let model = run
        .design_model()
        .map_err(|e| format!("run.{}", e).replacen("run.", "design model: run.", 1))?;
    let period_s = config.control_period_s;
    let switching = SwitchingController::new(config, model, run.bumpless_time_constant_s)
        .map_err(|e| format!("controller: {e}"))?;
    if let Some(framing) = run.service_framing {
        node.set_service_framing(framing.to_service_framing());
    }
    let dds = |e: rosnode::NodeError| e.to_string();
    let states = node
        .subscription::<StateEstimate>(topics::STATE, qos::reliable())
        .map_err(dds)?;
    let disturbances = node
        .subscription::<AppliedDisturbance>(topics::DISTURBANCE, qos::reliable())
        .map_err(dds)?;
    let commands = node
        .publisher::<VoltageCommand>(topics::VOLTAGE_COMMAND, qos::reliable())
        .map_err(dds)?;
    let status = node
        .publisher::<ControllerStatus>(topics::CONTROLLER_STATUS, qos::status())
        .map_err(dds)?;
    let set_strategy = node
        .server::<SetStrategy>(topics::SET_STRATEGY)
        .map_err(dds)?;

    let (sender, parameter_events) = mpsc::channel();
    let gate = ParameterGate::new(node.name(), node.parameters().clone(), model, sender);
    let mut parameter_node = parameter_node(&node, &gate)?;
    let spinner = parameter_node
        .spinner()
        .map_err(|e| format!("parameter services: {e:?}"))?;
    std::thread::Builder::new()
        .name("controller parameters".into())
        .spawn(move || {
            if let Err(e) = futures::executor::block_on(spinner.spin()) {
                eprintln!("parameter services stopped: {e:?}");
            }
        })
        .map_err(|e| format!("parameter services thread: {e}"))?;

    node.log(
        LogLevel::Info,
        &format!(
            "{} mode, strategy {}, period {} s, design model {:?}, SetStrategy framed {:?}",
            match run.time_mode {
                TimeMode::Lockstep => "lockstep",
                TimeMode::Realtime => "realtime",
            },
            switching.strategy().name(),
            period_s,
            run.design_model,
            node.service_framing()
        ),
    );
    let mut io = Io {
        node,
        parameter_node,
        parameter_events,
        states,
        disturbances,
        commands,
        status,
        set_strategy,
        control: ControlLoop::new(switching),
        run,
        period_s,
        stop,
        ready: false,
    };
    match io.run.time_mode {
        TimeMode::Lockstep => io.lockstep(),
        TimeMode::Realtime => io.realtime(),
    }
    io.node.log(LogLevel::Info, "stopping (signal)");
    io.parameter_node.stop_spinner();
    Ok(true)
}

/// ros2-client's node that holds the declared parameters and serves the parameter services,
/// named like the RosNode (rosnode creates its own node without parameter options).
fn parameter_node(node: &RosNode, gate: &Arc<ParameterGate>) -> Result<Node, String> {
    let validating = Arc::clone(gate);
    let applying = Arc::clone(gate);
    let mut options = NodeOptions::new()
        .enable_rosout(false)
        .parameter_validator(Box::new(move |name, value| {
            validating.validate(name, value)
        }))
        .parameter_set_action(Box::new(move |name, value| applying.apply(name, value)));
    for (name, value) in declared_parameters(node.parameters(), node.name())? {
        options = options.declare_parameter(&name, value);
    }
    let name =
        NodeName::new(node.namespace(), node.name()).map_err(|e| format!("node name: {e:?}"))?;
    node.context()
        .new_node(name, options)
        .map_err(|e| format!("parameter node: {e:?}"))
}

fn to_state(message: &StateEstimate) -> State {
    State {
        position_m: message.position,
        velocity_m_s: message.velocity,
        tilt_rad: message.tilt,
        tilt_rate_rad_s: message.tilt_rate,
    }
}

fn wall_clock_stamp() -> Time {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
        .unwrap_or(0);
    Time::from_nanos(nanos).unwrap_or_default()
}

impl Io {
    fn log_pending(&mut self) {
        for line in self.control.take_log_lines() {
            let level = if line.starts_with("rejected") || line.starts_with("commanding 0 V") {
                LogLevel::Warn
            } else {
                LogLevel::Info
            };
            self.node.log(level, &line);
        }
    }

    fn mark_ready(&mut self) {
        if !self.ready {
            self.ready = true;
            println!("{} {}", topics::READY_LINE_PREFIX, self.node.name());
            let _ = std::io::stdout().flush();
        }
    }

    /// Parameter sets accepted or refused since the last call, applied in order.
    fn apply_parameter_events(&mut self) {
        while let Ok(event) = self.parameter_events.try_recv() {
            match event {
                ParameterEvent::Applied { name, config } => {
                    if let Err(e) = self.control.reconfigure(*config) {
                        self.control.reject(format!("set {name}: {e}"));
                    } else {
                        self.node
                            .log(LogLevel::Info, &format!("parameter {name} set"));
                    }
                }
                ParameterEvent::Rejected(why) => self.control.reject(why),
            }
        }
        self.log_pending();
    }

    /// Answers every pending SetStrategy request (through the `strategy` parameter, so the
    /// parameter and the running strategy never disagree).
    fn serve_set_strategy(&mut self) {
        loop {
            let (id, request) = match self.set_strategy.receive_request() {
                Ok(Some(request)) => request,
                Ok(None) => break,
                Err(e) => {
                    self.control
                        .reject(format!("SetStrategy request failed to decode: {e:?}"));
                    continue;
                }
            };
            let response = self.set_strategy_response(&request.strategy);
            if let Err(e) = self.set_strategy.send_response(id, response) {
                self.node
                    .log(LogLevel::Warn, &format!("SetStrategy response: {e:?}"));
            }
        }
        self.apply_parameter_events();
    }

    fn set_strategy_response(&mut self, requested: &str) -> SetStrategyResponse {
        let allowed = Strategy::ALL.map(Strategy::name).join(", ");
        let Some(strategy) = Strategy::parse(requested.trim()) else {
            let message = format!("unknown strategy '{requested}'; allowed: {allowed}");
            self.control.reject(format!("SetStrategy: {message}"));
            return SetStrategyResponse {
                success: false,
                message,
            };
        };
        let before = self.control.strategy();
        let set = self.parameter_node.set_parameter(
            "strategy",
            ParameterValue::String(strategy.name().to_string()),
        );
        self.apply_parameter_events();
        match set {
            Ok(()) if self.control.strategy() == strategy => SetStrategyResponse {
                success: true,
                message: if before == strategy {
                    format!("{} already active", strategy.name())
                } else {
                    format!("{} → {} (bumpless)", before.name(), strategy.name())
                },
            },
            Ok(()) => SetStrategyResponse {
                success: false,
                message: format!(
                    "{} could not be started (see last_rejection)",
                    strategy.name()
                ),
            },
            Err(e) => SetStrategyResponse {
                success: false,
                message: e,
            },
        }
    }

    fn publish_command(&self, stamp: Time, output: controller::ControlOutput) -> VoltageCommand {
        let command = VoltageCommand {
            header: Header::new(stamp, ""),
            voltage: output.voltage_v,
            saturated: output.saturated,
        };
        if let Err(e) = self.commands.publish(command.clone()) {
            self.node
                .log(LogLevel::Warn, &format!("publishing the command: {e:?}"));
        }
        command
    }

    fn publish_status(&self, stamp: Time, loop_period_s: f64) {
        let status = self.control.status(Header::new(stamp, ""), loop_period_s);
        if let Err(e) = self.status.publish(status) {
            self.node
                .log(LogLevel::Warn, &format!("publishing the status: {e:?}"));
        }
    }

    /// Lockstep: one command per new state stamp, the cached one for a repeated stamp.
    fn lockstep(&mut self) {
        let status_every = self
            .run
            .status_every_steps(self.control.switching().config());
        let mut answered: Option<VoltageCommand> = None;
        let mut pending: Option<StateEstimate> = None;
        // Position offsets by disturbance stamp (ns); older than the last answer are dropped.
        let mut offsets_m: BTreeMap<i64, f64> = BTreeMap::new();
        let mut steps: u64 = 0;
        let mut last_step: Option<Instant> = None;
        while !self.stop.is_set() {
            self.serve_set_strategy();
            self.drain_disturbances(|stamp, offset| {
                offsets_m.insert(stamp.as_nanos(), offset);
            });
            // While a state waits for its disturbance, only peek at the states: blocking here
            // would hold the answer back by a whole poll period every step.
            let state_wait = if pending.is_some() {
                Duration::from_micros(20)
            } else {
                LOCKSTEP_POLL
            };
            match rosnode::receive(&self.states, state_wait) {
                Ok(Some(state)) => {
                    self.mark_ready();
                    let stamp = state.header.stamp;
                    match &answered {
                        Some(command) if command.header.stamp == stamp => {
                            // A re-sent state: the same answer, the controller untouched.
                            if let Err(e) = self.commands.publish(command.clone()) {
                                self.node
                                    .log(LogLevel::Warn, &format!("re-publishing: {e:?}"));
                            }
                        }
                        Some(command) if command.header.stamp > stamp => {
                            self.control.reject(format!(
                                "state stamped {} s is older than the last answered ({} s)",
                                stamp.as_secs_f64(),
                                command.header.stamp.as_secs_f64()
                            ));
                        }
                        _ => pending = Some(state),
                    }
                }
                Ok(None) => {}
                Err(e) => self
                    .control
                    .reject(format!("state sample failed to decode: {e:?}")),
            }
            if let Some(state) = pending.take() {
                let stamp_ns = state.header.stamp.as_nanos();
                let newest_disturbance = offsets_m.last_key_value().map(|(&t, _)| t);
                if self.run.wait_for_disturbance && newest_disturbance.is_none_or(|t| t < stamp_ns)
                {
                    pending = Some(state);
                    self.log_pending();
                    continue;
                }
                // The disturbance stamped t_k, or the newest before it.
                let offset_m = offsets_m
                    .range(..=stamp_ns)
                    .next_back()
                    .map(|(_, &offset)| offset)
                    .unwrap_or(0.0);
                let output = self
                    .control
                    .step(&to_state(&state), offset_m, self.period_s, None);
                let command = self.publish_command(state.header.stamp, output);
                answered = Some(command);
                let now = Instant::now();
                let loop_period_s = last_step.map_or(0.0, |t| (now - t).as_secs_f64());
                last_step = Some(now);
                if steps.is_multiple_of(status_every) {
                    self.publish_status(state.header.stamp, loop_period_s);
                }
                steps += 1;
                // Keep the offset in force at t_k: the next state may come before a new one.
                let keep_from = offsets_m
                    .range(..=stamp_ns)
                    .next_back()
                    .map_or(stamp_ns, |(&t, _)| t);
                offsets_m = offsets_m.split_off(&keep_from);
            }
            self.log_pending();
        }
    }

    /// Takes every disturbance sample received; `keep` gets each finite one.
    fn drain_disturbances(&mut self, mut keep: impl FnMut(Time, f64)) {
        loop {
            match self.disturbances.take() {
                Ok(Some((disturbance, _info))) => {
                    if disturbance.position_offset.is_finite() {
                        keep(disturbance.header.stamp, disturbance.position_offset);
                    } else {
                        self.control.reject(format!(
                            "disturbance position_offset not finite: {}",
                            disturbance.position_offset
                        ));
                    }
                }
                Ok(None) => break,
                Err(e) => self
                    .control
                    .reject(format!("disturbance sample failed to decode: {e:?}")),
            }
        }
    }

    /// Realtime: a fixed-rate loop at the control period on the newest state.
    fn realtime(&mut self) {
        let period = Duration::from_secs_f64(self.period_s);
        let status_period = Duration::from_secs_f64(self.run.status_period_s);
        let mut newest: Option<(StateEstimate, Instant)> = None;
        let mut offset_m = 0.0;
        let mut next_tick = Instant::now() + period;
        let mut last_tick: Option<Instant> = None;
        let mut next_status = Instant::now();
        while !self.stop.is_set() {
            let now = Instant::now();
            if next_tick > now {
                std::thread::sleep(next_tick - now);
            }
            let tick = Instant::now();
            // A long stall (debugger, overload) restarts the grid instead of bursting to catch up.
            next_tick = if tick > next_tick + period {
                tick + period
            } else {
                next_tick + period
            };
            let loop_period_s = last_tick.map_or(0.0, |t| (tick - t).as_secs_f64());
            last_tick = Some(tick);

            self.serve_set_strategy();
            self.drain_disturbances(|_, offset| offset_m = offset);
            loop {
                match self.states.take() {
                    Ok(Some((state, _info))) => newest = Some((state, Instant::now())),
                    Ok(None) => break,
                    Err(e) => self
                        .control
                        .reject(format!("state sample failed to decode: {e:?}")),
                }
            }
            if newest.is_some() {
                self.mark_ready();
            }
            let age = newest
                .as_ref()
                .map(|(_, received)| tick.saturating_duration_since(*received));
            let hold =
                stale_reason(age, self.run.stale_state_periods, self.period_s).map(Hold::Stale);
            let (state, stamp) = match &newest {
                Some((message, _)) => (to_state(message), message.header.stamp),
                None => (State::UPRIGHT, Time::default()),
            };
            let output = self.control.step(&state, offset_m, self.period_s, hold);
            self.publish_command(stamp, output);
            if tick >= next_status {
                self.publish_status(wall_clock_stamp(), loop_period_s);
                next_status = tick + status_period;
            }
            self.log_pending();
        }
        // The motors must not keep the last voltage once nobody updates it.
        let stamp = newest.map(|(m, _)| m.header.stamp).unwrap_or_default();
        self.publish_command(stamp, controller::ControlOutput::default());
    }
}
