//! A balancebot node: its own DDS participant, resolved names, parameters, `/rosout`, and the
//! publishers, subscriptions and services it creates with explicit QoS.

use crate::args::{ArgsError, Remap, RosArgs};
use crate::console;
use crate::discovery::{DdsConfig, EnvError};
use crate::names::{self, NameError};
use crate::rt::{PublishStats, context_switches, monotonic_ns};
use crate::static_peers::{RelaySockets, StaticPeerRelay};
use crate::throttle::LogThrottle;
use balancebot_msgs::{RosMessage, RosService};
use params::{ConfigError, ParameterSet, Validate};
use ros2_client::dds::rustdds::{QosPolicies, QosPolicyBuilder, TopicKind, policy};
use ros2_client::log::LogLevel;
use ros2_client::rosout::RosoutRaw;
use ros2_client::{
    Client, Context, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, Server,
    ServiceMapping, Subscription, WriteError,
};
use serde::de::DeserializeOwned;
use std::fmt;
use std::str::FromStr;
use std::sync::Mutex;
use std::thread::JoinHandle;
use std::time::Instant;

/// Why a node could not be set up or could not create an endpoint.
#[derive(Debug)]
pub enum NodeError {
    Args(ArgsError),
    Env(EnvError),
    Name(NameError),
    Config(ConfigError),
    Dds(String),
}

impl fmt::Display for NodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NodeError::Args(e) => e.fmt(f),
            NodeError::Env(e) => e.fmt(f),
            NodeError::Name(e) => e.fmt(f),
            NodeError::Config(e) => e.fmt(f),
            NodeError::Dds(e) => write!(f, "DDS: {e}"),
        }
    }
}

impl std::error::Error for NodeError {}

impl From<ArgsError> for NodeError {
    fn from(e: ArgsError) -> Self {
        NodeError::Args(e)
    }
}
impl From<EnvError> for NodeError {
    fn from(e: EnvError) -> Self {
        NodeError::Env(e)
    }
}
impl From<NameError> for NodeError {
    fn from(e: NameError) -> Self {
        NodeError::Name(e)
    }
}
impl From<ConfigError> for NodeError {
    fn from(e: ConfigError) -> Self {
        NodeError::Config(e)
    }
}

fn dds<E: fmt::Debug>(what: &str) -> impl FnOnce(E) -> NodeError + '_ {
    move |e| NodeError::Dds(format!("{what}: {e:?}"))
}

/// Which RPC-over-DDS framing the node's services use: the peer's RMW decides.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ServiceFraming {
    /// rmw_fastrtps (Jazzy's default RMW) and ros2-client's own parameter services.
    Enhanced,
    /// rmw_cyclonedds_cpp.
    Cyclone,
}

impl ServiceFraming {
    /// `Cyclone` when `RMW_IMPLEMENTATION` names rmw_cyclonedds, else `Enhanced`.
    pub fn from_env() -> ServiceFraming {
        match std::env::var("RMW_IMPLEMENTATION") {
            Ok(rmw) if rmw.starts_with("rmw_cyclonedds") => ServiceFraming::Cyclone,
            _ => ServiceFraming::Enhanced,
        }
    }

    fn mapping(self) -> ServiceMapping {
        match self {
            ServiceFraming::Enhanced => ServiceMapping::Enhanced,
            ServiceFraming::Cyclone => ServiceMapping::Cyclone,
        }
    }
}

impl FromStr for ServiceFraming {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        match text.to_ascii_lowercase().as_str() {
            "enhanced" | "fastdds" | "fastrtps" => Ok(ServiceFraming::Enhanced),
            "cyclone" | "cyclonedds" => Ok(ServiceFraming::Cyclone),
            _ => Err(format!(
                "service mapping '{text}': expected enhanced or cyclone"
            )),
        }
    }
}

/// How to set a node up, beyond what `--ros-args` says.
#[derive(Clone, Debug)]
pub struct NodeSetup {
    /// Node name unless `-r __node:=…` says otherwise.
    pub name: String,
    /// Namespace unless `-r __ns:=…` says otherwise.
    pub namespace: String,
    pub dds: DdsConfig,
    pub service_framing: ServiceFraming,
    /// Parameters known before `--params-file` and `-p` (e.g. built-in configuration files).
    pub parameters: ParameterSet,
}

impl NodeSetup {
    /// Node `name` in `/`, DDS and service framing from the environment.
    pub fn from_env(name: &str) -> Result<NodeSetup, NodeError> {
        Ok(NodeSetup {
            name: name.to_string(),
            namespace: "/".to_string(),
            dds: DdsConfig::from_env()?,
            service_framing: ServiceFraming::from_env(),
            parameters: ParameterSet::new(),
        })
    }
}

/// `base`, then every `--params-file` in order, then the `-p` overrides for `node_name`.
pub fn load_parameters(
    mut base: ParameterSet,
    ros_args: &RosArgs,
    node_name: &str,
) -> Result<ParameterSet, ConfigError> {
    for file in &ros_args.params_files {
        base.load_file(file)?;
    }
    for param in &ros_args.params {
        base.set_override(node_name, &param.name, &param.value)?;
    }
    Ok(base)
}

/// A running ROS 2 node of balancebot.
pub struct RosNode {
    /// `ROS_STATIC_PEERS`' relay, if any: first, so that it stops before the participant goes.
    _static_peers: Option<StaticPeerRelay>,
    node: Node,
    context: Context,
    name: String,
    namespace: String,
    remaps: Vec<Remap>,
    parameters: ParameterSet,
    service_framing: ServiceFraming,
    min_stderr_level: LogLevel,
    /// Repeating messages are written once per period (stderr and `/rosout` alike).
    throttle: Mutex<LogThrottle>,
}

impl RosNode {
    /// Creates the node with its own participant (see [`DdsConfig::create_context`]), `/rosout`
    /// logging and ros2-client's parameter services; prints `--ros-args` warnings to `/rosout`.
    pub fn new(setup: NodeSetup, ros_args: &RosArgs) -> Result<RosNode, NodeError> {
        RosNode::with_node_options(setup, ros_args, |options, _, _| Ok(options))
    }

    /// As [`RosNode::new`], with `options` completing ros2-client's `NodeOptions` before the
    /// node exists, given the merged parameters and the node's name: e.g. declared parameters
    /// with a validator and a set action, so that this one node also serves the parameter
    /// services (a second ros2-client node of the same name would show twice in
    /// `ros2 node list`). The options come in with `/rosout` enabled.
    pub fn with_node_options(
        setup: NodeSetup,
        ros_args: &RosArgs,
        options: impl FnOnce(NodeOptions, &ParameterSet, &str) -> Result<NodeOptions, NodeError>,
    ) -> Result<RosNode, NodeError> {
        let name = ros_args.node_name.clone().unwrap_or(setup.name);
        let namespace = crate::args::normalize_namespace(
            ros_args.namespace.as_deref().unwrap_or(&setup.namespace),
        );
        names::expand("~", &namespace, &name)?;
        let parameters = load_parameters(setup.parameters, ros_args, &name)?;
        let min_stderr_level = parse_log_level(&ros_args.log_levels, &name)?;
        // read once, here, so that a bad value stops the node before its participant exists
        crate::qos::publish_mode()?;
        crate::qos::reliable_send_window()?;
        // host names are looked up once, before any DDS socket exists; the relay's sockets are
        // bound before the participant, which announces itself while it is built
        let static_peers = setup.dds.static_peer_addresses()?;
        let relay_sockets = match static_peers.is_empty() {
            true => None,
            false => Some(
                RelaySockets::bind(
                    setup.dds.domain_id,
                    &format!("{}/{name}", namespace.trim_end_matches('/')),
                )
                .map_err(|e| NodeError::Dds(format!("ROS_STATIC_PEERS: binding the relay: {e}")))?,
            ),
        };
        let context = setup
            .dds
            .create_context()
            .map_err(dds("creating the participant"))?;
        let node_name = NodeName::new(&namespace, &name)
            .map_err(|e| NodeError::Name(NameError(format!("node name: {e:?}"))))?;
        let options = options(NodeOptions::new().enable_rosout(true), &parameters, &name)?;
        let node = context
            .new_node(node_name, options)
            .map_err(dds("creating the node"))?;
        let static_peers = match relay_sockets {
            None => None,
            Some(sockets) => Some(
                StaticPeerRelay::start(
                    sockets,
                    context.domain_participant(),
                    static_peers,
                    &node.fully_qualified_name(),
                )
                .map_err(|e| {
                    NodeError::Dds(format!("ROS_STATIC_PEERS: starting the relay: {e}"))
                })?,
            ),
        };
        let node = RosNode {
            _static_peers: static_peers,
            node,
            context,
            name,
            namespace,
            remaps: ros_args.remaps.clone(),
            parameters,
            service_framing: setup.service_framing,
            min_stderr_level,
            throttle: Mutex::new(LogThrottle::default()),
        };
        for warning in ros_args.warnings.iter().chain(&setup.dds.warnings()) {
            node.log(LogLevel::Warn, warning);
        }
        Ok(node)
    }

    /// Parses `std::env::args()` and sets up node `name` from the environment; returns the node
    /// and the arguments left for clap.
    pub fn from_env(name: &str) -> Result<(RosNode, Vec<String>), NodeError> {
        let (own_args, ros_args) = RosArgs::from_env()?;
        let node = RosNode::new(NodeSetup::from_env(name)?, &ros_args)?;
        Ok((node, own_args))
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// `/ns/name`.
    pub fn fully_qualified_name(&self) -> String {
        self.node.fully_qualified_name()
    }

    /// The fully qualified name `name` stands for in this node (namespace, `~`, remaps).
    pub fn resolve(&self, name: &str) -> Result<String, NameError> {
        names::resolve(name, &self.namespace, &self.name, &self.remaps)
    }

    /// The node's parameters: base set, `--params-file`s and `-p` overrides.
    pub fn parameters(&self) -> &ParameterSet {
        &self.parameters
    }

    /// This node's typed, validated parameter section under `prefix`.
    pub fn read_params<T: DeserializeOwned + Validate>(
        &self,
        prefix: &str,
    ) -> Result<T, ConfigError> {
        self.parameters.read(&self.name, prefix)
    }

    pub fn service_framing(&self) -> ServiceFraming {
        self.service_framing
    }

    pub fn set_service_framing(&mut self, framing: ServiceFraming) {
        self.service_framing = framing;
    }

    fn ros_name(&self, name: &str) -> Result<Name, NodeError> {
        let resolved = self.resolve(name)?;
        Name::parse(&resolved).map_err(|e| NodeError::Name(NameError(format!("{resolved}: {e:?}"))))
    }

    /// A publisher of `M` on topic `name` (resolved; DDS topic `rt/…`). A reliable one gets a
    /// send window of [`crate::qos::reliable_send_window`] samples (RustDDS takes it from the
    /// topic's resource limits, which ros2-client's profile cannot carry), so that a reader
    /// which stopped acknowledging does not fill it before its lease ends (`qos` module docs).
    pub fn publisher<M: RosMessage>(
        &mut self,
        name: &str,
        qos: QosProfile,
    ) -> Result<Publisher<M>, NodeError> {
        let topic_name = self.ros_name(name)?;
        let window = match qos.reliability {
            ros2_client::qos::Reliability::Reliable { .. } => crate::qos::writer_send_window()?,
            _ => None,
        };
        let topic = match window {
            Some(window) => {
                let dds_qos = QosPolicies::from(&qos).modify_by(
                    &QosPolicyBuilder::new()
                        .resource_limits(policy::ResourceLimits {
                            max_samples: window,
                            max_instances: 1,
                            max_samples_per_instance: window,
                        })
                        .build(),
                );
                self.context
                    .domain_participant()
                    .create_topic(
                        format!("rt{}", self.resolve(name)?),
                        M::message_type_name().dds_msg_type(),
                        &dds_qos,
                        TopicKind::NoKey,
                    )
                    .map_err(dds("creating the topic"))?
            }
            None => self
                .node
                .create_topic(&topic_name, M::message_type_name(), &qos)
                .map_err(dds("creating the topic"))?,
        };
        self.node
            .create_publisher::<M>(&topic, Some(qos))
            .map_err(dds("creating the publisher"))
    }

    /// [`RosNode::publisher`] with every call timed ([`LoopPublisher`]): the publishers of a
    /// node's loop.
    pub fn loop_publisher<M: RosMessage>(
        &mut self,
        name: &str,
        qos: QosProfile,
    ) -> Result<LoopPublisher<M>, NodeError> {
        Ok(LoopPublisher {
            publisher: self.publisher(name, qos.clone())?,
            stats: PublishStats::new(name),
            timed: true,
            name: name.to_string(),
            qos,
        })
    }

    /// A subscription to `M` on topic `name`; a malformed sample comes out of `take` as an error.
    pub fn subscription<M: RosMessage + 'static>(
        &mut self,
        name: &str,
        qos: QosProfile,
    ) -> Result<Subscription<M>, NodeError> {
        let topic_name = self.ros_name(name)?;
        let topic = self
            .node
            .create_topic(&topic_name, M::message_type_name(), &qos)
            .map_err(dds("creating the topic"))?;
        self.node
            .create_subscription::<M>(&topic, Some(qos))
            .map_err(dds("creating the subscription"))
    }

    /// A server of service `S` on `name`, framed as [`Self::service_framing`] says.
    pub fn server<S: RosService>(
        &mut self,
        name: &str,
    ) -> Result<Server<S::Request, S::Response>, NodeError> {
        let service_name = self.ros_name(name)?;
        let qos = crate::qos::services();
        self.node
            .create_server::<S::Request, S::Response>(
                self.service_framing.mapping(),
                &service_name,
                &S::service_type_name(),
                qos.clone(),
                qos,
            )
            .map_err(dds("creating the service server"))
    }

    /// A client of service `S` on `name`, framed as [`Self::service_framing`] says.
    pub fn client<S: RosService>(
        &mut self,
        name: &str,
    ) -> Result<Client<S::Request, S::Response>, NodeError> {
        let service_name = self.ros_name(name)?;
        let qos = crate::qos::services();
        self.node
            .create_client::<S::Request, S::Response>(
                self.service_framing.mapping(),
                &service_name,
                &S::service_type_name(),
                qos.clone(),
                qos,
            )
            .map_err(dds("creating the service client"))
    }

    /// Logs to `/rosout` and, at or above `--log-level`, to stderr. A message of the same
    /// shape as one written less than [`crate::throttle::DEFAULT_PERIOD`] ago is only counted
    /// (ROS's `*_THROTTLE`), and a closed stderr is ignored.
    pub fn log(&self, level: LogLevel, message: &str) {
        let admitted = match self.throttle.lock() {
            Ok(mut throttle) => throttle.admit(message, Instant::now()),
            Err(_) => Some(message.to_string()),
        };
        let Some(message) = admitted else {
            return;
        };
        let message = message.as_str();
        if level as u8 >= self.min_stderr_level as u8 {
            console::err(format_args!(
                "[{}] [{}]: {message}",
                level_name(level),
                self.fully_qualified_name()
            ));
        }
        let stamp = ros2_client::builtin_interfaces::Time::now();
        self.node.rosout_raw(
            stamp,
            level,
            &self.name,
            message,
            file!(),
            "RosNode::log",
            line!(),
        );
    }

    /// Runs ros2-client's spinner (parameter services, graph events) on its own thread.
    pub fn spawn_spinner(&mut self) -> Result<JoinHandle<()>, NodeError> {
        let spinner = self.node.spinner().map_err(dds("creating the spinner"))?;
        std::thread::Builder::new()
            .name(format!("spin {}", self.name))
            .spawn(move || {
                if let Err(e) = futures::executor::block_on(spinner.spin()) {
                    console::err(format_args!("spinner stopped: {e:?}"));
                }
            })
            .map_err(dds("starting the spinner thread"))
    }

    /// ros2-client's node, for what this wrapper does not cover.
    pub fn inner(&mut self) -> &mut Node {
        &mut self.node
    }

    /// The node's DDS participant context.
    pub fn context(&self) -> &Context {
        &self.context
    }
}

fn level_name(level: LogLevel) -> &'static str {
    match level {
        LogLevel::Debug => "DEBUG",
        LogLevel::Info => "INFO",
        LogLevel::Warn => "WARN",
        LogLevel::Error => "ERROR",
        LogLevel::Fatal => "FATAL",
    }
}

/// The stderr threshold from `--log-level LEVEL` or `--log-level NODE:=LEVEL` (last one wins).
fn parse_log_level(levels: &[String], node_name: &str) -> Result<LogLevel, ArgsError> {
    let mut chosen = LogLevel::Info;
    for spec in levels {
        let level = match spec.split_once(":=") {
            Some((logger, level)) if logger == node_name => level,
            Some(_) => continue,
            None => spec.as_str(),
        };
        chosen = match level.to_ascii_lowercase().as_str() {
            "debug" => LogLevel::Debug,
            "info" => LogLevel::Info,
            "warn" | "warning" => LogLevel::Warn,
            "error" => LogLevel::Error,
            "fatal" => LogLevel::Fatal,
            _ => return Err(ArgsError(format!("--log-level {spec}: unknown level"))),
        };
    }
    Ok(chosen)
}

/// Failed publishes of a node's loop: the first is logged (naming its topic), the rest only
/// counted, for the node's summary, so that a loop that cannot publish does not flood the log.
#[derive(Clone, Copy, Debug, Default)]
pub struct PublishFailures {
    count: u64,
}

impl PublishFailures {
    pub fn check<E: fmt::Debug>(&mut self, node: &RosNode, topic: &str, result: Result<(), E>) {
        if let Err(error) = result {
            self.count += 1;
            if self.count == 1 {
                node.log(
                    LogLevel::Warn,
                    &format!("publishing {topic} failed: {error:?} (further failures are counted)"),
                );
            }
        }
    }

    pub fn count(&self) -> u64 {
        self.count
    }
}

/// A loop's publisher: [`Publisher::publish`] timed. Each call's wall time is recorded, with
/// whether the thread gave the processor away during it (a voluntary context switch: the call
/// waited inside DDS, a code stall) and whether it was preempted (an involuntary one: the
/// wall time holds another thread's work, a machine stall). A full send window
/// (`WouldBlock`) is a drop: counted, the first logged.
pub struct LoopPublisher<M: serde::Serialize> {
    publisher: Publisher<M>,
    stats: PublishStats,
    timed: bool,
    /// What the publisher was made from, to make it again ([`LoopPublisher::publish_renewing`]).
    name: String,
    qos: QosProfile,
}

/// How one [`LoopPublisher::publish`] went.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Published {
    Sent,
    /// The send window was full: the sample went to nobody.
    Dropped,
    Failed,
}

impl<M: serde::Serialize> LoopPublisher<M> {
    pub fn publish(&mut self, message: M) -> Published {
        let result = if self.timed {
            let before = context_switches();
            let started = monotonic_ns();
            let result = self.publisher.publish(message);
            let elapsed = monotonic_ns().saturating_sub(started);
            let after = context_switches();
            self.stats.record_at(
                started,
                elapsed,
                after.voluntary != before.voluntary,
                after.involuntary != before.involuntary,
            );
            result
        } else {
            self.stats.calls += 1;
            self.publisher.publish(message)
        };
        match result {
            Ok(()) => Published::Sent,
            Err(WriteError::WouldBlock { .. }) => {
                self.stats.dropped += 1;
                Published::Dropped
            }
            Err(_) => {
                self.stats.failed += 1;
                Published::Failed
            }
        }
    }

    /// [`LoopPublisher::publish`], logging the first drop and the first failure on `node`.
    pub fn publish_logged(&mut self, node: &RosNode, message: M) -> Published {
        let outcome = self.publish(message);
        self.log_first(node, outcome);
        outcome
    }

    fn log_first(&self, node: &RosNode, outcome: Published) {
        let first = match outcome {
            Published::Sent => false,
            Published::Dropped => self.stats.dropped == 1,
            Published::Failed => self.stats.failed == 1,
        };
        if first {
            node.log(
                LogLevel::Warn,
                &format!(
                    "publishing {}: {} (further ones are counted)",
                    self.stats.topic,
                    if outcome == Published::Dropped {
                        "the reliable send window is full (a reader stopped acknowledging): sample dropped"
                    } else {
                        "failed"
                    }
                ),
            );
        }
    }

    /// [`LoopPublisher::publish_logged`], and when the send window is full, the writer is
    /// replaced by a new one (same topic and QoS, a new GUID) and `message` published on it:
    /// a reliable reader that fell a window behind (partitioned, or slower than the writer)
    /// loses its backlog and starts again from the new writer, instead of holding the window
    /// full for every reader, the loop's own included (`qos::reliable_send_window`). The new
    /// writer reaches a reader only once that reader has discovered it (on the same host a
    /// few ms measured), so the readers miss a few samples; each replacement is counted
    /// (`renewed`) and logged. A replacement that fails leaves the old writer (a drop).
    ///
    /// `make` makes the message: called once, and again for the new writer (no clone, so no
    /// allocation, on the usual path).
    pub fn publish_renewing(&mut self, node: &mut RosNode, make: impl Fn() -> M) -> Published
    where
        M: RosMessage,
    {
        let outcome = self.publish(make());
        let reliable = matches!(
            self.qos.reliability,
            ros2_client::qos::Reliability::Reliable { .. }
        );
        // the environment is read only on a drop: the usual path reads nothing
        if !(outcome == Published::Dropped && reliable && crate::qos::renew_full_writers()) {
            self.log_first(node, outcome);
            return outcome;
        }
        let started = monotonic_ns();
        match node.publisher::<M>(&self.name, self.qos.clone()) {
            Ok(fresh) => {
                // The old writer goes here: its readers unmatch it, its backlog is freed.
                self.publisher = fresh;
                let took_us = monotonic_ns().saturating_sub(started) as f64 / 1e3;
                self.stats.renewed += 1;
                self.stats.longest_renewal_us = self.stats.longest_renewal_us.max(took_us);
                node.log(
                    LogLevel::Warn,
                    &format!(
                        "publishing {}: the send window was full (a reliable reader fell {} samples behind): writer replaced in {:.1} ms ({} so far)",
                        self.stats.topic,
                        crate::qos::reliable_send_window().unwrap_or(crate::qos::RELIABLE_SEND_WINDOW),
                        took_us / 1e3,
                        self.stats.renewed
                    ),
                );
                // Sent again on the new writer: not a drop unless that fails too.
                self.stats.dropped -= 1;
                self.publish_logged(node, make())
            }
            Err(e) => {
                node.log(
                    LogLevel::Error,
                    &format!(
                        "publishing {}: replacing the full writer failed: {e}",
                        self.stats.topic
                    ),
                );
                self.log_first(node, outcome);
                outcome
            }
        }
    }

    pub fn stats(&self) -> &PublishStats {
        &self.stats
    }

    /// Reserves the stats' buffers now, so that a later slow call does not allocate.
    pub fn reserve_stats(&mut self) {
        self.stats
            .slow_calls
            .reserve_exact(crate::rt::STALL_LOG_CAPACITY);
    }

    /// Whether calls are timed (two `getrusage` and two clock reads each; on by default). A
    /// lockstep loop, which has no deadline, turns it off.
    pub fn set_timed(&mut self, timed: bool) {
        self.timed = timed;
    }

    /// The publisher itself (untimed).
    pub fn inner(&self) -> &Publisher<M> {
        &self.publisher
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_levels_parse_globally_and_per_node() {
        let levels = ["warn".to_string(), "other:=debug".to_string()];
        assert_eq!(
            parse_log_level(&levels, "ctl").unwrap() as u8,
            LogLevel::Warn as u8
        );
        assert_eq!(
            parse_log_level(&levels, "other").unwrap() as u8,
            LogLevel::Debug as u8
        );
        assert!(parse_log_level(&["loud".to_string()], "ctl").is_err());
    }

    #[test]
    fn parameters_stack_files_then_overrides() {
        let dir = std::env::temp_dir().join(format!("rosnode-params-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("p.yaml");
        std::fs::write(
            &file,
            "ctl:\n  ros__parameters:\n    gain: 1.0\n    rate: 100\n",
        )
        .unwrap();
        let (_, args) = RosArgs::split([
            "n",
            "--ros-args",
            "--params-file",
            file.to_str().unwrap(),
            "-p",
            "gain:=2.5",
        ])
        .unwrap();
        #[derive(serde::Deserialize)]
        struct P {
            gain: f64,
            rate: u32,
        }
        impl Validate for P {
            fn validate(&self) -> Result<(), params::ParamError> {
                Ok(())
            }
        }
        let set = load_parameters(ParameterSet::new(), &args, "ctl").unwrap();
        let p: P = set.read("ctl", "").unwrap();
        assert_eq!((p.gain, p.rate), (2.5, 100));
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn service_framing_parses() {
        assert_eq!(
            "Cyclone".parse::<ServiceFraming>(),
            Ok(ServiceFraming::Cyclone)
        );
        assert_eq!(
            "enhanced".parse::<ServiceFraming>(),
            Ok(ServiceFraming::Enhanced)
        );
        assert!("basic".parse::<ServiceFraming>().is_err());
    }
}
