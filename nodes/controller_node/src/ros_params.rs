//! The node's parameters as ROS 2 parameters: declared on ros2-client's node, validated on set
//! by building a candidate configuration, and handed to the control loop when applied.
//!
//! ros2-client 0.12.1 declares parameters only when a node is created
//! (`NodeOptions::declare_parameter`), with one validator and one set action
//! (`NodeOptions::parameter_validator` / `parameter_set_action`, each
//! `Fn(&str, &ParameterValue) -> Result<(), String>`), which its spinner's `set_parameters`
//! and `set_parameters_atomically` services call (Enhanced framing). Undeclared names and type
//! changes are refused by ros2-client itself. rosnode's `RosNode` creates its node with default
//! options, so the controller declares its parameters on a second ros2-client node of the same
//! name on the same participant (see [`crate::node`]).

use controller::config::ControllerConfig;
use params::ParameterSet;
use plant_sim::linearize::LinearModel;
use ros2_client::ParameterValue;
use serde_yaml_ng::Value;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Parameter sets validated per second at most, with bursts up to as many (a whole parameter
/// file at once fits). Each set costs a copy of the parameters and a configuration check, a
/// millisecond or so of CPU: 1,000 sets a second took 70 % of a core on a 2-core machine and
/// made the realtime loops there miss deadlines. Sets beyond the rate are refused, counted and
/// answered with the reason.
pub const PARAMETER_SETS_PER_S: f64 = 200.0;

/// A token bucket of [`PARAMETER_SETS_PER_S`].
#[derive(Debug)]
struct RateLimit {
    tokens: f64,
    refilled: Instant,
}

impl RateLimit {
    fn new(now: Instant) -> RateLimit {
        RateLimit {
            tokens: PARAMETER_SETS_PER_S,
            refilled: now,
        }
    }

    /// True when one more set may be validated at `now`.
    fn take(&mut self, now: Instant) -> bool {
        let elapsed_s = now.saturating_duration_since(self.refilled).as_secs_f64();
        self.tokens = (self.tokens + elapsed_s * PARAMETER_SETS_PER_S).min(PARAMETER_SETS_PER_S);
        self.refilled = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// The keys the loop reads at start-up only.
const FIXED_AT_START: &[&str] = &["control_period_s"];
const RUN_GROUP: &str = "run";

/// What a parameter set told the control loop.
#[derive(Clone, Debug)]
pub enum ParameterEvent {
    /// A set was accepted: the new configuration.
    Applied {
        name: String,
        config: Box<ControllerConfig>,
    },
    /// A set was refused (already answered to the caller; the loop counts it).
    Rejected(String),
}

/// Every parameter of `node` in `set` (wildcard and own sections merged), as ROS 2 values.
pub fn declared_parameters(
    set: &ParameterSet,
    node: &str,
) -> Result<Vec<(String, ParameterValue)>, String> {
    let text = set.to_params_file(node);
    let root: Value = serde_yaml_ng::from_str(&text).map_err(|e| format!("parameters: {e}"))?;
    let mut out = Vec::new();
    if let Some(section) = root
        .as_mapping()
        .and_then(|nodes| nodes.values().next())
        .and_then(|section| section.get("ros__parameters"))
    {
        flatten("", section, &mut out)?;
    }
    Ok(out)
}

fn flatten(
    prefix: &str,
    value: &Value,
    out: &mut Vec<(String, ParameterValue)>,
) -> Result<(), String> {
    if let Value::Mapping(map) = value {
        for (key, value) in map {
            let key = key
                .as_str()
                .ok_or_else(|| format!("parameter under '{prefix}': key is not a string"))?;
            let name = if prefix.is_empty() {
                key.to_string()
            } else {
                format!("{prefix}.{key}")
            };
            flatten(&name, value, out)?;
        }
        return Ok(());
    }
    out.push((prefix.to_string(), to_parameter_value(prefix, value)?));
    Ok(())
}

fn to_parameter_value(name: &str, value: &Value) -> Result<ParameterValue, String> {
    let unsupported = || format!("parameter '{name}': {value:?} has no ROS 2 parameter type");
    Ok(match value {
        Value::Bool(b) => ParameterValue::Boolean(*b),
        Value::Number(n) if n.is_i64() => ParameterValue::Integer(n.as_i64().unwrap_or_default()),
        Value::Number(n) => ParameterValue::Double(n.as_f64().ok_or_else(unsupported)?),
        Value::String(s) => ParameterValue::String(s.clone()),
        Value::Sequence(items) if items.iter().all(|v| v.is_bool()) => {
            ParameterValue::BooleanArray(items.iter().filter_map(Value::as_bool).collect())
        }
        Value::Sequence(items) if items.iter().all(|v| v.is_i64()) => {
            ParameterValue::IntegerArray(items.iter().filter_map(Value::as_i64).collect())
        }
        // A list mixing integers and doubles (`[1000, 0.5]`) is a list of doubles.
        Value::Sequence(items) if items.iter().all(Value::is_number) => {
            ParameterValue::DoubleArray(items.iter().filter_map(Value::as_f64).collect())
        }
        Value::Sequence(items) if items.iter().all(Value::is_string) => {
            ParameterValue::StringArray(
                items
                    .iter()
                    .filter_map(|v| v.as_str().map(str::to_string))
                    .collect(),
            )
        }
        _ => return Err(unsupported()),
    })
}

/// `value` in the YAML syntax of a `-p name:=value` override.
pub fn to_yaml_text(value: &ParameterValue) -> Result<String, String> {
    fn double(x: &f64) -> String {
        // `{:?}` keeps a decimal point (`2.0`), so YAML reads a double back, never an integer.
        match x {
            x if x.is_nan() => ".nan".to_string(),
            x if x.is_infinite() && *x > 0.0 => ".inf".to_string(),
            x if x.is_infinite() => "-.inf".to_string(),
            x => format!("{x:?}"),
        }
    }
    fn quoted(s: &str) -> String {
        format!("'{}'", s.replace('\'', "''"))
    }
    fn list<T>(items: &[T], each: impl Fn(&T) -> String) -> String {
        format!(
            "[{}]",
            items.iter().map(each).collect::<Vec<_>>().join(", ")
        )
    }
    Ok(match value {
        ParameterValue::Boolean(b) => b.to_string(),
        ParameterValue::Integer(i) => i.to_string(),
        ParameterValue::Double(x) => double(x),
        ParameterValue::String(s) => quoted(s),
        ParameterValue::BooleanArray(v) => list(v, bool::to_string),
        ParameterValue::IntegerArray(v) => list(v, i64::to_string),
        ParameterValue::DoubleArray(v) => list(v, double),
        ParameterValue::StringArray(v) => list(v, |s| quoted(s)),
        ParameterValue::NotSet | ParameterValue::ByteArray(_) => {
            return Err("deleting a parameter or setting bytes is not supported".to_string());
        }
    })
}

/// Judges and applies parameter sets: shared by ros2-client's validator and set action (they
/// run on its spinner thread, or on the loop's thread for a set the node makes itself).
pub struct ParameterGate {
    node: String,
    model: LinearModel,
    /// The accepted parameters so far (files, overrides, then every applied set).
    accepted: Mutex<ParameterSet>,
    events: Mutex<Sender<ParameterEvent>>,
    limit: Mutex<RateLimit>,
    /// Set while the node itself sets a parameter (SetStrategy, already paced by its loop).
    own_set: AtomicBool,
}

impl ParameterGate {
    pub fn new(
        node: &str,
        parameters: ParameterSet,
        model: LinearModel,
        events: Sender<ParameterEvent>,
    ) -> Arc<ParameterGate> {
        Arc::new(ParameterGate {
            node: node.to_string(),
            model,
            accepted: Mutex::new(parameters),
            events: Mutex::new(events),
            limit: Mutex::new(RateLimit::new(Instant::now())),
            own_set: AtomicBool::new(false),
        })
    }

    /// Runs `set` (the node setting one of its own parameters) outside the rate limit.
    pub fn own_set<T>(&self, set: impl FnOnce() -> T) -> T {
        self.own_set.store(true, Ordering::SeqCst);
        let result = set();
        self.own_set.store(false, Ordering::SeqCst);
        result
    }

    fn within_rate(&self) -> bool {
        if self.own_set.load(Ordering::SeqCst) {
            return true;
        }
        match self.limit.lock() {
            Ok(mut limit) => limit.take(Instant::now()),
            Err(poisoned) => poisoned.into_inner().take(Instant::now()),
        }
    }

    fn current(&self) -> ParameterSet {
        match self.accepted.lock() {
            Ok(set) => set.clone(),
            Err(poisoned) => poisoned.into_inner().clone(),
        }
    }

    fn send(&self, event: ParameterEvent) {
        if let Ok(events) = self.events.lock() {
            // The loop may have stopped; then nobody needs to know.
            let _ = events.send(event);
        }
    }

    /// The parameter set with `name := value`, its configuration, and whether it differs from
    /// the accepted one.
    fn candidate(
        &self,
        name: &str,
        value: &ParameterValue,
    ) -> Result<(ParameterSet, ControllerConfig, bool), String> {
        let current = self.current();
        let mut candidate = current.clone();
        let text = to_yaml_text(value).map_err(|e| format!("{name}: {e}"))?;
        candidate
            .set_override_from(&self.node, name, &text, "set_parameters")
            .map_err(|e| e.to_string())?;
        let unchanged = candidate.to_params_file(&self.node) == current.to_params_file(&self.node);
        if !unchanged
            && (name == RUN_GROUP || name.starts_with("run.") || FIXED_AT_START.contains(&name))
        {
            return Err(format!(
                "{name} is read at start-up only; restart the node to change it"
            ));
        }
        let config = ControllerConfig::read(&candidate, &self.node, &[RUN_GROUP])
            .map_err(|e| e.to_string())?;
        controller::switching::check_candidate(&config, &self.model)
            .map_err(|e| format!("parameter set refused: {e}"))?;
        Ok((candidate, config, !unchanged))
    }

    /// ros2-client's validator: accept `name := value` if the resulting configuration builds.
    pub fn validate(&self, name: &str, value: &ParameterValue) -> Result<(), String> {
        if !self.within_rate() {
            let why = format!(
                "refused: parameter sets arrive faster than {PARAMETER_SETS_PER_S} per second"
            );
            self.send(ParameterEvent::Rejected(format!("set {name}: {why}")));
            return Err(why);
        }
        self.candidate(name, value).map(|_| ()).inspect_err(|why| {
            self.send(ParameterEvent::Rejected(format!("set {name}: {why}")));
        })
    }

    /// ros2-client's set action: commit `name := value` and hand the loop its configuration.
    pub fn apply(&self, name: &str, value: &ParameterValue) -> Result<(), String> {
        let (candidate, config, changed) = self.candidate(name, value)?;
        if changed {
            match self.accepted.lock() {
                Ok(mut set) => *set = candidate,
                Err(poisoned) => *poisoned.into_inner() = candidate,
            }
            self.send(ParameterEvent::Applied {
                name: name.to_string(),
                config: Box::new(config),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc;

    const PARAMS: &str = balancebot_config::NODE_PRESET.text;

    #[test]
    fn parameter_sets_beyond_the_rate_are_refused_until_the_bucket_refills() {
        let t0 = Instant::now();
        let mut limit = RateLimit::new(t0);
        let burst = PARAMETER_SETS_PER_S as usize;
        assert!((0..burst).all(|_| limit.take(t0)));
        assert!(!limit.take(t0));
        // 10 ms later: two more (200/s), then refused again
        let later = t0 + std::time::Duration::from_millis(10);
        assert!(limit.take(later) && limit.take(later));
        assert!(!limit.take(later));
        // a long pause refills it to the burst, not beyond
        let much_later = t0 + std::time::Duration::from_secs(60);
        assert_eq!(
            (0..2 * burst).filter(|_| limit.take(much_later)).count(),
            burst
        );
    }

    #[test]
    fn a_flood_of_sets_is_refused_with_the_reason_and_the_nodes_own_sets_pass() {
        let (gate, events) = gate();
        let value = ParameterValue::Double(11.0);
        // Checked sets take far less than 1/200 s each: a refusal comes after about the burst.
        let why = (0..20 * PARAMETER_SETS_PER_S as usize)
            .find_map(|_| gate.validate("voltage_limit_v", &value).err())
            .expect("a refusal");
        assert!(why.contains("faster than"), "{why}");
        assert!(
            events
                .try_iter()
                .any(|e| matches!(e, ParameterEvent::Rejected(_)))
        );
        assert!(
            gate.own_set(|| gate.validate("voltage_limit_v", &value))
                .is_ok()
        );
    }

    fn gate() -> (Arc<ParameterGate>, mpsc::Receiver<ParameterEvent>) {
        let mut set = ParameterSet::new();
        set.load_str(PARAMS, "preset").unwrap();
        set.set_override("controller", "run.time_mode", "lockstep")
            .unwrap();
        let model = crate::run_config::RunConfig::default()
            .design_model()
            .unwrap();
        let (tx, rx) = mpsc::channel();
        (ParameterGate::new("controller", set, model, tx), rx)
    }

    #[test]
    fn declared_parameters_cover_every_key_with_its_type() {
        let (gate, _) = gate();
        let declared = declared_parameters(&gate.current(), "controller").unwrap();
        let get = |n: &str| {
            declared
                .iter()
                .find(|(k, _)| k == n)
                .map(|(_, v)| v.clone())
        };
        assert_eq!(get("strategy"), Some(ParameterValue::String("lqr".into())));
        assert_eq!(get("pd.kp"), Some(ParameterValue::Double(142.5)));
        assert_eq!(
            get("lqr.q_diagonal"),
            Some(ParameterValue::DoubleArray(vec![1000.0, 0.0, 15.0, 1.0]))
        );
        assert_eq!(
            get("run.time_mode"),
            Some(ParameterValue::String("lockstep".into()))
        );
        // What ros2-client does at node creation: every declared value passes both callbacks.
        for (name, value) in &declared {
            gate.validate(name, value).unwrap();
            gate.apply(name, value).unwrap();
        }
    }

    #[test]
    fn sets_are_validated_by_building_the_candidate() {
        let (gate, events) = gate();
        let smc = ParameterValue::String("smc".into());
        gate.validate("strategy", &smc).unwrap();
        gate.apply("strategy", &smc).unwrap();
        match events.try_recv().unwrap() {
            ParameterEvent::Applied { config, .. } => {
                assert_eq!(config.strategy.name(), "smc")
            }
            other => panic!("{other:?}"),
        }
        for (name, value) in [
            ("strategy", ParameterValue::String("pid".into())),
            ("pd.kp", ParameterValue::Double(f64::NAN)),
            ("lqr.r", ParameterValue::Double(-1.0)),
            ("control_period_s", ParameterValue::Double(0.002)),
            ("run.time_mode", ParameterValue::String("realtime".into())),
        ] {
            assert!(gate.validate(name, &value).is_err(), "{name} accepted");
            assert!(matches!(events.try_recv(), Ok(ParameterEvent::Rejected(_))));
        }
        let q = ParameterValue::DoubleArray(vec![500.0, 0.0, 10.0, 1.0]);
        gate.apply("lqr.q_diagonal", &q).unwrap();
        match events.try_recv().unwrap() {
            ParameterEvent::Applied { config, .. } => {
                let lqr = config.builtin::<controller::lqr::LqrConfig>();
                assert_eq!(lqr.q_diagonal, [500.0, 0.0, 10.0, 1.0])
            }
            other => panic!("{other:?}"),
        }
    }
}
