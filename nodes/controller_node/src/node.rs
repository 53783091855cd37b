//! The controller node's DDS shell: parameters, endpoints, and the lockstep and realtime loops
//! around [`ControlLoop`].

use crate::control_loop::{ControlLoop, stale_hold};
use crate::ros_params::{ParameterEvent, ParameterGate, declared_parameters};
use crate::run_config::{RunConfig, TimeMode};
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::std_msgs::Header;
use balancebot_msgs::{
    AppliedDisturbance, ControllerStatus, SetStrategy, SetStrategyRequest, SetStrategyResponse,
    StateEstimate, VoltageCommand,
};
use controller::config::ControllerConfig;
use controller::supervisor::Supervisor;
use controller::{Strategy, registry};
use plant_sim::State;
use ros2_client::{NodeOptions, ParameterValue};
use rosnode::rt::{LatencyHistogram, StallEvent, StallLog, TimingReport, monotonic_ns};
use rosnode::{
    LogLevel, LoopPublisher, NodeSetup, RosArgs, RosNode, Server, Subscription, qos, topics,
};
use std::collections::BTreeMap;
use std::io::Write as _;
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

pub const NODE_NAME: &str = topics::CONTROLLER_NODE;

/// The base configuration before `--params-file` and `-p`: the preset for the Table-1 plant,
/// so the node runs without any file. Only its `controller` section is read.
pub(crate) const BUILTIN_PARAMETERS: &str = balancebot_config::NODE_PRESET.text;

/// How long one wait for a state blocks, so services and parameters stay served (lockstep).
const LOCKSTEP_WAIT_LIMIT: Duration = Duration::from_millis(5);

/// Realtime: how often service requests and parameter sets are taken. Not per state: each
/// look costs a few system calls, and a set taking effect within 5 ms is soon enough.
const HOUSEKEEPING_PERIOD: Duration = Duration::from_millis(5);

/// Realtime: how soon the watchdog looks again when it woke just before the staleness limit.
const WATCHDOG_RECHECK: Duration = Duration::from_micros(50);

/// Realtime: a state stamped further than this ahead of the system clock is refused. Without
/// it one state stamped in the far future (sec = 2³¹−1) would make every later real state
/// "out of order" and so starve the loop; the margin leaves room for clock skew between hosts.
const FUTURE_STAMP_LIMIT: Duration = Duration::from_secs(5);

/// SetStrategy requests answered per housekeeping pass (realtime): a switch checks and builds
/// a configuration on the loop's thread (about a millisecond), so a flood waits in its DDS
/// queue (keep-last, the rest dropped there) instead of holding the loop away from the states.
const SET_STRATEGY_PER_PASS: usize = 2;

/// Inputs the node refused (or only counted), reported on `controller/status` as diagnostic
/// entries so a hostile or broken peer shows without reading the log.
#[derive(Debug, Default)]
struct InputCounters {
    /// States with a non-finite field: not stepped, not answered.
    rejected_states: u64,
    /// States stamped more than [`FUTURE_STAMP_LIMIT`] ahead of the system clock: refused.
    future_states: u64,
    /// States older than the newest answered: ignored.
    out_of_order_states: u64,
    /// States with the newest answered stamp again: not answered twice.
    duplicate_states: u64,
    /// Disturbances with a non-finite position offset: ignored.
    rejected_disturbances: u64,
    /// Parameter sets refused (by validation or when applied).
    rejected_parameter_sets: u64,
    /// Parameter sets applied.
    applied_parameter_sets: u64,
    /// SetStrategy requests received, and those answered `success = false`.
    set_strategy_requests: u64,
    rejected_set_strategy_requests: u64,
}

impl InputCounters {
    fn entries(&self) -> [(&'static str, u64); 9] {
        [
            ("rejected_states", self.rejected_states),
            ("future_states", self.future_states),
            ("out_of_order_states", self.out_of_order_states),
            ("duplicate_states", self.duplicate_states),
            ("rejected_disturbances", self.rejected_disturbances),
            ("rejected_parameter_sets", self.rejected_parameter_sets),
            ("applied_parameter_sets", self.applied_parameter_sets),
            ("set_strategy_requests", self.set_strategy_requests),
            (
                "rejected_set_strategy_requests",
                self.rejected_set_strategy_requests,
            ),
        ]
    }

    fn describe(&self) -> String {
        self.entries()
            .iter()
            .map(|(name, value)| format!("{name}={value}"))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// True when every field of `state` the control law reads is finite.
fn state_is_finite(state: &StateEstimate) -> bool {
    [state.position, state.velocity, state.tilt, state.tilt_rate]
        .iter()
        .all(|v| v.is_finite())
}

/// Everything the loops read and write.
struct Io {
    /// Also serves the parameter services (declared parameters, validated by the gate).
    node: RosNode,
    /// The node's own parameter sets (SetStrategy) go through it outside its rate limit.
    gate: Arc<ParameterGate>,
    parameter_events: Receiver<ParameterEvent>,
    states: Subscription<StateEstimate>,
    disturbances: Subscription<AppliedDisturbance>,
    commands: LoopPublisher<VoltageCommand>,
    status: LoopPublisher<ControllerStatus>,
    set_strategy: Server<SetStrategyRequest, SetStrategyResponse>,
    control: ControlLoop,
    run: RunConfig,
    period_s: f64,
    stop: rosnode::StopFlag,
    ready: bool,
    counters: InputCounters,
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
    if let Some(defaults) = registry::defaults_file(NODE_NAME) {
        setup
            .parameters
            .load_str(&defaults, "the registered controllers' defaults")
            .map_err(|e| e.to_string())?;
    }
    setup
        .parameters
        .load_str(
            BUILTIN_PARAMETERS,
            &format!("{} (built in)", balancebot_config::NODE_PRESET.path),
        )
        .map_err(|e| e.to_string())?;
    // The real-time options act before the participant exists, so that RustDDS's threads,
    // which carry the loop's messages, inherit the priority.
    let node_name = ros_args
        .node_name
        .clone()
        .unwrap_or_else(|| NODE_NAME.to_string());
    let early = rosnode::load_parameters(setup.parameters.clone(), &ros_args, &node_name)
        .map_err(|e| e.to_string())?;
    let early_run: RunConfig = early.read(&node_name, "run").map_err(|e| e.to_string())?;
    early_run.realtime_options().apply()?;
    let (sender, parameter_events) = mpsc::channel();
    let mut own_gate = None;
    // The gate validates and applies parameter sets; it needs the merged parameters, which
    // exist only once rosnode has read the files, so it is made inside the options hook.
    let mut node = RosNode::with_node_options(setup, &ros_args, |options, parameters, name| {
        let run: RunConfig = parameters.read(name, "run")?;
        let model = run
            .design_model()
            .map_err(|e| params::ConfigError::new(format!("design model: run.{e}")))?;
        let gate = ParameterGate::new(name, parameters.clone(), model, sender);
        own_gate = Some(Arc::clone(&gate));
        parameter_options(options, parameters, name, &gate)
            .map_err(|e| rosnode::NodeError::Config(params::ConfigError::new(e)))
    })
    .map_err(|e| e.to_string())?;
    let gate = own_gate.ok_or("the parameter gate was not made")?;
    let run: RunConfig = node.read_params("run").map_err(|e| e.to_string())?;
    let config = ControllerConfig::read(node.parameters(), node.name(), &["run"])
        .map_err(|e| e.to_string())?;
    let model = run
        .design_model()
        .map_err(|e| format!("run.{}", e).replacen("run.", "design model: run.", 1))?;
    let period_s = config.control_period_s;
    let supervisor = Supervisor::build(config, model, run.bumpless_time_constant_s)
        .map_err(|e| format!("controller: {e}"))?;
    if let Some(framing) = run.service_framing {
        node.set_service_framing(framing.to_service_framing());
    }
    let dds = |e: rosnode::NodeError| e.to_string();
    let states = node
        .subscription::<StateEstimate>(topics::STATE, qos::reliable())
        .map_err(dds)?;
    let disturbances = node
        .subscription::<AppliedDisturbance>(topics::DISTURBANCE, qos::disturbance())
        .map_err(dds)?;
    let mut commands = node
        .loop_publisher::<VoltageCommand>(topics::VOLTAGE_COMMAND, qos::reliable())
        .map_err(dds)?;
    let mut status = node
        .loop_publisher::<ControllerStatus>(topics::CONTROLLER_STATUS, qos::status())
        .map_err(dds)?;
    // Lockstep has no deadline to keep: its calls are not timed.
    let timed = run.time_mode == TimeMode::Realtime;
    commands.set_timed(timed);
    status.set_timed(timed);
    commands.reserve_stats();
    status.reserve_stats();
    let set_strategy = node
        .server::<SetStrategy>(topics::SET_STRATEGY)
        .map_err(dds)?;

    let _spinner = node
        .spawn_spinner()
        .map_err(|e| format!("parameter services: {e}"))?;

    node.log(
        LogLevel::Info,
        &format!(
            "{} mode, strategy {}, period {} s, design model {:?}, SetStrategy framed {:?}; {}",
            match run.time_mode {
                TimeMode::Lockstep => "lockstep",
                TimeMode::Realtime => "realtime",
            },
            supervisor.strategy().name(),
            period_s,
            run.design_model,
            node.service_framing(),
            run.realtime_options().describe()
        ),
    );
    let mut io = Io {
        node,
        gate,
        parameter_events,
        states,
        disturbances,
        commands,
        status,
        set_strategy,
        control: ControlLoop::new(supervisor),
        run,
        period_s,
        stop,
        ready: false,
        counters: InputCounters::default(),
    };
    match io.run.time_mode {
        TimeMode::Lockstep => io.lockstep(),
        TimeMode::Realtime => io.realtime(),
    }
    io.node.log(LogLevel::Info, "stopping (signal)");
    io.node.inner().stop_spinner();
    Ok(true)
}

/// `options` with every parameter declared, validated and applied through `gate`, so that
/// ros2-client's parameter services (`ros2 param get/set/list`) serve them.
fn parameter_options(
    mut options: NodeOptions,
    parameters: &params::ParameterSet,
    name: &str,
    gate: &Arc<ParameterGate>,
) -> Result<NodeOptions, String> {
    let validating = Arc::clone(gate);
    let applying = Arc::clone(gate);
    options = options
        .parameter_validator(Box::new(move |name, value| {
            validating.validate(name, value)
        }))
        .parameter_set_action(Box::new(move |name, value| applying.apply(name, value)));
    for (name, value) in declared_parameters(parameters, name)? {
        options = options.declare_parameter(&name, value);
    }
    Ok(options)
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
            rosnode::outln!("{} {}", topics::READY_LINE_PREFIX, self.node.name());
            let _ = std::io::stdout().flush();
        }
    }

    /// Parameter sets accepted or refused since the last call. Each accepted set carries the
    /// whole configuration, so only the newest is applied: a flood of sets costs the loop one
    /// reconfiguration per call, not one per set (the ones it superseded count as applied).
    fn apply_parameter_events(&mut self) {
        let mut newest = None;
        while let Ok(event) = self.parameter_events.try_recv() {
            match event {
                ParameterEvent::Applied { name, config } => {
                    if newest.replace((name, config)).is_some() {
                        self.counters.applied_parameter_sets += 1;
                    }
                }
                ParameterEvent::Rejected(why) => {
                    self.counters.rejected_parameter_sets += 1;
                    self.control.reject(why)
                }
            }
        }
        if let Some((name, config)) = newest {
            if let Err(e) = self.control.reconfigure(*config) {
                self.counters.rejected_parameter_sets += 1;
                self.control.reject(format!("set {name}: {e}"));
            } else {
                self.counters.applied_parameter_sets += 1;
                self.node
                    .log(LogLevel::Info, &format!("parameter {name} set"));
            }
        }
        self.log_pending();
    }

    /// Answers pending SetStrategy requests, at most `limit` (through the `strategy`
    /// parameter, so the parameter and the running strategy never disagree).
    fn serve_set_strategy(&mut self, limit: usize) {
        for _ in 0..limit {
            let (id, request) = match self.set_strategy.receive_request() {
                Ok(Some(request)) => request,
                Ok(None) => break,
                Err(e) => {
                    self.control
                        .reject(format!("SetStrategy request failed to decode: {e:?}"));
                    continue;
                }
            };
            self.counters.set_strategy_requests += 1;
            let response = self.set_strategy_response(&request.strategy);
            if !response.success {
                self.counters.rejected_set_strategy_requests += 1;
            }
            if let Err(e) = self.set_strategy.send_response(id, response) {
                self.node
                    .log(LogLevel::Warn, &format!("SetStrategy response: {e:?}"));
            }
        }
        self.apply_parameter_events();
    }

    fn set_strategy_response(&mut self, requested: &str) -> SetStrategyResponse {
        let allowed = registry::names();
        let Some(strategy) = Strategy::parse(requested.trim()) else {
            let message = format!("unknown strategy '{requested}'; allowed: {allowed}");
            self.control.reject(format!("SetStrategy: {message}"));
            return SetStrategyResponse {
                success: false,
                message,
            };
        };
        // Sets made through the parameter services first, so `before` is what they left.
        self.apply_parameter_events();
        let before = self.control.strategy();
        if before == strategy {
            // The `strategy` parameter already says so: nothing to check or set.
            return SetStrategyResponse {
                success: true,
                message: format!("{} already active", strategy.name()),
            };
        }
        let value = ParameterValue::String(strategy.name().to_string());
        let gate = Arc::clone(&self.gate);
        let node = &mut self.node;
        let set = gate.own_set(|| node.inner().set_parameter("strategy", value));
        self.apply_parameter_events();
        match set {
            Ok(()) if self.control.strategy() == strategy => SetStrategyResponse {
                success: true,
                message: format!("{} → {} (bumpless)", before.name(), strategy.name()),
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

    fn publish_command(
        &mut self,
        stamp: Time,
        output: controller::ControlOutput,
    ) -> VoltageCommand {
        let command = VoltageCommand {
            header: Header::new(stamp, ""),
            voltage: output.voltage_v,
            saturated: output.saturated,
        };
        self.commands
            .publish_renewing(&mut self.node, || command.clone());
        command
    }

    fn publish_status(&mut self, stamp: Time, loop_period_s: f64) {
        let mut status = self.control.status(Header::new(stamp, ""), loop_period_s);
        for (name, value) in self.counters.entries() {
            status.diagnostic_names.push(name.to_string());
            status.diagnostic_values.push(value as f64);
        }
        self.status.publish_logged(&self.node, status);
    }

    /// Lockstep: one command per new state stamp, the cached one for a repeated stamp.
    fn lockstep(&mut self) {
        let status_every = self
            .run
            .status_every_steps(self.control.switching().config());
        let waiter = rosnode::Waiter::new();
        let mut answered: Option<VoltageCommand> = None;
        let mut pending: Option<StateEstimate> = None;
        // Position offsets by disturbance stamp (ns); older than the last answer are dropped.
        let mut offsets_m: BTreeMap<i64, f64> = BTreeMap::new();
        let mut steps: u64 = 0;
        let mut last_step: Option<Instant> = None;
        while !self.stop.is_set() {
            self.drain_disturbances(Some(&waiter), |stamp, offset| {
                offsets_m.insert(stamp.as_nanos(), offset);
            });
            let mut took_a_state = true;
            match waiter.take(&self.states) {
                Ok(Some(state)) => {
                    self.mark_ready();
                    let stamp = state.header.stamp;
                    match &answered {
                        Some(command) if command.header.stamp == stamp => {
                            // A re-sent state: the same answer, the controller untouched.
                            self.commands
                                .publish_renewing(&mut self.node, || command.clone());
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
                Ok(None) => took_a_state = false,
                Err(e) => self
                    .control
                    .reject(format!("state sample failed to decode: {e:?}")),
            }
            if let Some(state) = pending.take() {
                let stamp_ns = state.header.stamp.as_nanos();
                let newest_disturbance = offsets_m.last_key_value().map(|(&t, _)| t);
                if self.run.wait_for_disturbance && newest_disturbance.is_none_or(|t| t < stamp_ns)
                {
                    // Both subscriptions are armed now: the disturbance wakes the wait below.
                    pending = Some(state);
                } else {
                    self.answer_lockstep(
                        &state,
                        &mut offsets_m,
                        &mut answered,
                        steps,
                        status_every,
                        &mut last_step,
                    );
                    steps += 1;
                }
            }
            // Services after the answer: the plant waits for the command, not for them.
            self.serve_set_strategy(usize::MAX);
            self.log_pending();
            if !took_a_state {
                // Woken by a state or a disturbance; the timeout keeps services and
                // parameter sets served while the plant is quiet.
                waiter.park_until(Instant::now() + LOCKSTEP_WAIT_LIMIT);
            }
        }
    }

    /// Steps the controller on `state` (lockstep) with the position offset in force at its
    /// stamp, publishes the command and, every `status_every` steps, the status.
    fn answer_lockstep(
        &mut self,
        state: &StateEstimate,
        offsets_m: &mut BTreeMap<i64, f64>,
        answered: &mut Option<VoltageCommand>,
        steps: u64,
        status_every: u64,
        last_step: &mut Option<Instant>,
    ) {
        let stamp_ns = state.header.stamp.as_nanos();
        // The disturbance stamped t_k, or the newest before it.
        let offset_m = offsets_m
            .range(..=stamp_ns)
            .next_back()
            .map(|(_, &offset)| offset)
            .unwrap_or(0.0);
        let output = self
            .control
            .step(&to_state(state), offset_m, self.period_s, None);
        // The command first: it is what the plant waits for.
        *answered = Some(self.publish_command(state.header.stamp, output));
        let now = Instant::now();
        let loop_period_s = last_step.map_or(0.0, |t| (now - t).as_secs_f64());
        *last_step = Some(now);
        if steps.is_multiple_of(status_every) {
            self.publish_status(state.header.stamp, loop_period_s);
        }
        // Keep the offset in force at t_k: the next state may come before a new one.
        let keep_from = offsets_m
            .range(..=stamp_ns)
            .next_back()
            .map_or(stamp_ns, |(&t, _)| t);
        *offsets_m = offsets_m.split_off(&keep_from);
    }

    /// Takes every disturbance sample received; `keep` gets each finite one. With a `waiter`,
    /// the subscription is left armed to wake it.
    fn drain_disturbances(
        &mut self,
        waiter: Option<&rosnode::Waiter>,
        mut keep: impl FnMut(Time, f64),
    ) {
        loop {
            let taken = match waiter {
                Some(waiter) => waiter.take(&self.disturbances),
                None => rosnode::try_take(&self.disturbances),
            };
            match taken {
                Ok(Some(disturbance)) => {
                    if disturbance.position_offset.is_finite() {
                        keep(disturbance.header.stamp, disturbance.position_offset);
                    } else {
                        self.counters.rejected_disturbances += 1;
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

    /// Realtime: each new state stamp is answered with one command as soon as it arrives. A
    /// timer is left only as the watchdog: once the newest state is older than
    /// `run.stale_state_periods` periods, zero is commanded every period (stamped with that
    /// state's stamp) and the status says why, until a fresh state comes. Before the first
    /// state nothing is commanded (there is nobody to answer; the plant holds its initial
    /// state until its first answer), the status still says why.
    fn realtime(&mut self) {
        let period = Duration::from_secs_f64(self.period_s);
        let status_period = Duration::from_secs_f64(self.run.status_period_s);
        let stale_after = period * self.run.stale_state_periods;
        let waiter = rosnode::Waiter::new();
        let mut timing = RealtimeTiming::new(period);
        let mut newest: Option<(StateEstimate, Instant)> = None;
        let mut offset_m = 0.0;
        let mut last_step: Option<Instant> = None;
        let started = Instant::now();
        let mut next_status = started;
        let mut next_housekeeping = started;
        let mut next_watchdog = started;
        while !self.stop.is_set() {
            match waiter.take(&self.states) {
                Ok(Some(state)) => {
                    let received = Instant::now();
                    let woken_ns = timing.taken(waiter.take_woken_ns());
                    self.mark_ready();
                    if !state_is_finite(&state) {
                        // Refused whole: not stepped (the output stays what the last good
                        // state gave), not answered, and not the newest for the stamp order.
                        self.counters.rejected_states += 1;
                        self.node.log(
                            LogLevel::Warn,
                            &format!(
                                "state stamped {:.3} s with a non-finite field refused ({} so far)",
                                state.header.stamp.as_secs_f64(),
                                self.counters.rejected_states
                            ),
                        );
                        continue;
                    }
                    let future_limit =
                        wall_clock_stamp().as_secs_f64() + FUTURE_STAMP_LIMIT.as_secs_f64();
                    if state.header.stamp.as_secs_f64() > future_limit {
                        self.counters.future_states += 1;
                        self.node.log(
                            LogLevel::Warn,
                            &format!(
                                "state stamped {:.3} s is more than {} s ahead of the system clock: refused ({} so far)",
                                state.header.stamp.as_secs_f64(),
                                FUTURE_STAMP_LIMIT.as_secs(),
                                self.counters.future_states
                            ),
                        );
                        continue;
                    }
                    let repeated = newest
                        .as_ref()
                        .is_some_and(|(m, _)| m.header.stamp == state.header.stamp);
                    let out_of_order = newest
                        .as_ref()
                        .is_some_and(|(m, _)| m.header.stamp > state.header.stamp);
                    if out_of_order {
                        // Older than one already answered (a reliable repair after a link
                        // outage): answering it now would command from the past.
                        self.counters.out_of_order_states += 1;
                        self.node.log(
                            LogLevel::Warn,
                            &format!(
                                "state stamped {:.3} s is older than the newest ({:.3} s): ignored (out of order)",
                                state.header.stamp.as_secs_f64(),
                                newest.as_ref().map_or(0.0, |(m, _)| m.header.stamp.as_secs_f64())
                            ),
                        );
                        continue;
                    }
                    if repeated {
                        self.counters.duplicate_states += 1;
                    } else {
                        self.drain_disturbances(None, |_, offset| offset_m = offset);
                        let output =
                            self.control
                                .step(&to_state(&state), offset_m, self.period_s, None);
                        self.publish_command(state.header.stamp, output);
                        timing.answered(woken_ns);
                        let loop_period_s = last_step.map_or(0.0, |t| (received - t).as_secs_f64());
                        last_step = Some(received);
                        if received >= next_status {
                            self.publish_status(wall_clock_stamp(), loop_period_s);
                            next_status = received + status_period;
                        }
                        self.log_pending();
                    }
                    newest = Some((state, received));
                    next_watchdog = received + stale_after;
                    // Every state that is there is answered before waiting again.
                    continue;
                }
                Ok(None) => {}
                Err(e) => {
                    self.control
                        .reject(format!("state sample failed to decode: {e:?}"));
                    self.log_pending();
                    continue;
                }
            }
            let now = Instant::now();
            if now >= next_housekeeping {
                self.serve_set_strategy(SET_STRATEGY_PER_PASS);
                next_housekeeping = now + HOUSEKEEPING_PERIOD;
            }
            if now >= next_watchdog {
                let age = newest
                    .as_ref()
                    .map(|(_, received)| now.saturating_duration_since(*received));
                match stale_hold(age, self.run.stale_state_periods, self.period_s) {
                    Some(hold) => {
                        self.drain_disturbances(None, |_, offset| offset_m = offset);
                        let state = newest
                            .as_ref()
                            .map_or(State::UPRIGHT, |(message, _)| to_state(message));
                        let output = self
                            .control
                            .step(&state, offset_m, self.period_s, Some(hold));
                        if let Some((message, _)) = &newest {
                            self.publish_command(message.header.stamp, output);
                        }
                        if now >= next_status {
                            self.publish_status(wall_clock_stamp(), 0.0);
                            next_status = now + status_period;
                        }
                        self.log_pending();
                        next_watchdog = if newest.is_some() {
                            now + period
                        } else {
                            next_status
                        };
                    }
                    // Woken a hair before the limit: look again just after it.
                    None => next_watchdog = now + WATCHDOG_RECHECK,
                }
            }
            waiter.park_until(next_watchdog.min(next_housekeeping));
        }
        // The motors must not keep the last voltage once nobody updates it.
        let stamp = newest.map(|(m, _)| m.header.stamp).unwrap_or_default();
        self.publish_command(stamp, controller::ControlOutput::default());
        let report = TimingReport {
            node: self.node.name().to_string(),
            options: self.run.realtime_options().describe(),
            cycles: timing.answers,
            missed: timing.missed,
            wake_latency: timing.wake.summary(),
            other: vec![("state_to_command".to_string(), timing.answer.summary())],
            publishers: vec![self.commands.stats().clone(), self.status.stats().clone()],
            wake_histogram_us: timing.wake.nonzero_buckets_us(),
            late_wakeups: timing.late.events().to_vec(),
        };
        rosnode::outln!("{}", report.line());
        rosnode::outln!(
            "controller realtime: {} states answered, {} later than one period after they arrived; wake-up latency {}; state to command {}; longest publish {:.3} ms (longest that waited in DDS {:.3} ms), {} dropped; inputs: {}",
            timing.answers,
            timing.missed,
            report.wake_latency,
            timing.answer.summary(),
            report.longest_publish_us() / 1e3,
            report.longest_blocked_publish_us() / 1e3,
            report.dropped(),
            self.counters.describe()
        );
    }
}

/// The realtime loop's timing: from the moment RustDDS had a state for the loop (its waiter
/// was woken) to the loop taking it (wake-up latency) and to the command being published; an
/// answer later than one control period after the state arrived is a missed deadline.
struct RealtimeTiming {
    period_ns: u64,
    wake: LatencyHistogram,
    answer: LatencyHistogram,
    late: StallLog,
    answers: u64,
    missed: u64,
}

impl RealtimeTiming {
    fn new(period: Duration) -> RealtimeTiming {
        RealtimeTiming {
            period_ns: period.as_nanos() as u64,
            wake: LatencyHistogram::new(),
            answer: LatencyHistogram::new(),
            late: StallLog::default(),
            answers: 0,
            missed: 0,
        }
    }

    /// A state was taken; `woken_ns` is when its wake-up came (none: it was already there).
    fn taken(&mut self, woken_ns: Option<u64>) -> Option<u64> {
        let now = monotonic_ns();
        if let Some(woken) = woken_ns.filter(|w| *w <= now) {
            self.wake.record(now - woken);
            self.late.note(woken, now - woken, StallEvent::WAKE);
        }
        woken_ns
    }

    /// Its command has been published.
    fn answered(&mut self, woken_ns: Option<u64>) {
        self.answers += 1;
        let now = monotonic_ns();
        if let Some(woken) = woken_ns.filter(|w| *w <= now) {
            self.answer.record(now - woken);
            if now - woken > self.period_ns {
                self.missed += 1;
            }
        }
    }
}
