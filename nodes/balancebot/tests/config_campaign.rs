//! Property-based campaign over the configuration (issue 15, item 2): random parameter files
//! built from the real schema — every key of config/robot.yaml, the presets, the scenarios,
//! the registered controllers' defaults and every disturbance profile's keys — with values
//! drawn from valid ranges, edges and invalid values (NaN, ±inf, 0, negative, huge, wrong
//! types, wrong lengths, unknown keys, duplicated keys, deep nesting, non-UTF-8 bytes), given as
//! a `--params-file` and as `-p` overrides, run through `setup::load` and, when accepted, a short
//! in-process run of every registered controller (`scenario::execute`).
//!
//! Property: every case is either refused with one line that names a key (or, for a file that
//! is not YAML or not UTF-8, the file), or runs to completion — within [`CASE_TIME_LIMIT`] and
//! [`CASE_MEMORY_LIMIT`] (peak live heap, counted by this binary's allocator) — and never
//! panics, aborts or hangs. Runs are capped at [`RUN_CAP_S`] of simulated time; that a longer
//! run is bounded is setup's run limits, tested in config_limits.rs.
//!
//! Cases: [`DEFAULT_CASES`] in CI (about 20 s on two cores); `CAMPAIGN_CASES=100000 cargo test
//! --release -p balancebot --test config_campaign -- --nocapture` for a long run, which prints
//! the tally (BENCHMARKS.md, "Property campaign over the configuration").

use balancebot::scenario;
use balancebot::setup::{self, Choices, PRESETS, ROBOT, SCENARIOS};
use disturbance::ProfileKind;
use params::ParameterSet;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Cases per CI run.
const DEFAULT_CASES: u32 = 1500;
/// Simulated time of each run of an accepted case, s.
const RUN_CAP_S: f64 = 0.05;
/// Wall time a case may take (load, plus a run of every registered controller).
const CASE_TIME_LIMIT: Duration = Duration::from_secs(5);
/// Peak live heap a case may take, bytes.
const CASE_MEMORY_LIMIT: usize = 256 << 20;

// --- a counting allocator: peak live heap per thread ------------------------------------------

struct Counting;

thread_local! {
    static LIVE: Cell<usize> = const { Cell::new(0) };
    static PEAK: Cell<usize> = const { Cell::new(0) };
}

fn grow(bytes: usize) {
    let _ = LIVE.try_with(|live| {
        let now = live.get() + bytes;
        live.set(now);
        let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
    });
}

fn shrink(bytes: usize) {
    let _ = LIVE.try_with(|live| live.set(live.get().saturating_sub(bytes)));
}

// SAFETY: every call goes to the system allocator unchanged; the counters are thread-local
// cells with const initialisers (no allocation, no destructor).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            grow(layout.size());
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            grow(layout.size());
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        shrink(layout.size());
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            shrink(layout.size());
            grow(new_size);
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

// --- the schema: every key with a valid value -------------------------------------------------

/// What a key holds, with a valid example.
#[derive(Clone, Debug)]
enum Kind {
    Number(f64),
    Bool(bool),
    /// One of these words (the first is the example).
    Word(Vec<String>),
    Text,
    Numbers(Vec<f64>),
}

/// `node.key` → kind, from the built-in files, the registered controllers' defaults and every
/// disturbance profile's keys.
fn schema() -> Vec<(String, Kind)> {
    let mut set = ParameterSet::new();
    if let Some(defaults) = controller::registry::defaults_file(setup::CONTROLLER_NODE) {
        set.load_str(&defaults, "defaults").unwrap();
    }
    set.load_str(ROBOT.text, ROBOT.path).unwrap();
    for file in PRESETS.iter().chain(SCENARIOS) {
        set.load_str(file.text, file.path).unwrap();
    }
    let words: BTreeMap<&str, Vec<String>> = [
        ("plant_sim.model", vec!["nonlinear", "paper-linear"]),
        ("controller.lqr.mode", vec!["weights", "gain"]),
        ("controller.flc.rules", vec!["symmetric", "table2"]),
        (
            "controller.run.design_model",
            vec!["nonlinear", "paper-linear"],
        ),
        (
            "disturbance.profile",
            vec![
                "pulse",
                "step",
                "ramp",
                "pulse-train",
                "random-pushes",
                "none",
            ],
        ),
        (
            "disturbance.injection",
            vec!["body-force", "pitch-torque", "voltage", "position-offset"],
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k, v.into_iter().map(String::from).collect()))
    .collect();
    let strategies: Vec<String> = controller::registry::strategies()
        .iter()
        .map(|s| s.name().to_string())
        .collect();
    let mut out = BTreeMap::new();
    for node in [
        setup::PLANT_NODE,
        setup::CONTROLLER_NODE,
        setup::DISTURBANCE_NODE,
        setup::RUN_NODE,
    ] {
        let Untyped(tree) = set.read(node, "").unwrap();
        let mut flat = Vec::new();
        flatten("", &tree, &mut flat);
        for (key, value) in flat {
            let full = format!("{node}.{key}");
            let kind = if full == "controller.strategy" {
                Kind::Word(strategies.clone())
            } else if let Some(w) = words.get(full.as_str()) {
                Kind::Word(w.clone())
            } else {
                match value {
                    serde_json::Value::Number(n) => Kind::Number(n.as_f64().unwrap()),
                    serde_json::Value::Bool(b) => Kind::Bool(b),
                    serde_json::Value::String(_) => Kind::Text,
                    serde_json::Value::Array(items) => {
                        Kind::Numbers(items.iter().filter_map(|v| v.as_f64()).collect())
                    }
                    _ => continue,
                }
            };
            out.insert(full, kind);
        }
    }
    // every profile's keys, with a value that suits its profile
    let examples: BTreeMap<&str, Kind> = [
        ("amplitude", Kind::Number(1.0)),
        ("start_s", Kind::Number(0.01)),
        ("duration_s", Kind::Number(0.02)),
        ("slope_per_s", Kind::Number(5.0)),
        ("end_s", Kind::Number(0.04)),
        ("hold", Kind::Bool(false)),
        ("width_s", Kind::Number(0.005)),
        ("period_s", Kind::Number(0.01)),
        ("count", Kind::Number(3.0)),
        ("seed", Kind::Number(7.0)),
        ("mean_interval_s", Kind::Number(0.01)),
        ("amplitude_min", Kind::Number(0.5)),
        ("amplitude_max", Kind::Number(1.0)),
        ("random_sign", Kind::Bool(true)),
    ]
    .into_iter()
    .collect();
    for profile in [
        ProfileKind::Pulse,
        ProfileKind::Step,
        ProfileKind::Ramp,
        ProfileKind::PulseTrain,
        ProfileKind::RandomPushes,
    ] {
        for key in profile.keys() {
            out.entry(format!("disturbance.{key}"))
                .or_insert_with(|| examples[key].clone());
        }
    }
    out.into_iter().collect()
}

/// A section as it is, untyped.
#[derive(serde::Deserialize)]
#[serde(transparent)]
struct Untyped(serde_json::Value);

impl params::Validate for Untyped {
    fn validate(&self) -> Result<(), params::ParamError> {
        Ok(())
    }
}

fn flatten(prefix: &str, value: &serde_json::Value, out: &mut Vec<(String, serde_json::Value)>) {
    match value {
        serde_json::Value::Object(m) => {
            for (k, v) in m {
                let key = if prefix.is_empty() {
                    k.to_string()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
        other => out.push((prefix.to_string(), other.clone())),
    }
}

// --- the values a case gives a key --------------------------------------------------------------

/// How a key's value is chosen.
#[derive(Clone, Debug)]
enum Pick {
    /// A valid value: the example scaled by a factor in [0.5, 2], another word of the set, …
    Valid(f64),
    /// An edge: 0, −0, range ends, tiny, the largest finite, π …
    Edge(usize),
    /// An invalid value of the right YAML type (NaN, ±inf, huge, negative, an unknown word, an
    /// array of the wrong length) or of the wrong type.
    Invalid(usize),
}

const EDGES: [&str; 16] = [
    "0",
    "-0.0",
    "1.0e-6",
    "0.01",
    "1000",
    "-1000",
    "3.141592653589793",
    "-3.141592653589793",
    "1.0e-9",
    "2.2250738585072014e-308",
    "1.7976931348623157e308",
    "100000",
    "1000000",
    "1",
    "-1",
    "0.5",
];

const INVALID: [&str; 18] = [
    ".nan",
    ".inf",
    "-.inf",
    "1.0e300",
    "-1.0e300",
    "-5",
    "abc",
    "true",
    "[1, 2]",
    "{a: 1}",
    "''",
    "~",
    "[1.0, .nan, 3.0, 4.0]",
    "[1.0, 2.0, 3.0]",
    "[1.0, 2.0, 3.0, 4.0, 5.0]",
    "[]",
    "!!binary aGk=",
    "0x10",
];

fn yaml_number(x: f64) -> String {
    let text = format!("{x:?}");
    if text.contains('.') || text.contains('e') || text.contains("inf") || text.contains("NaN") {
        text
    } else {
        format!("{text}.0")
    }
}

/// The YAML text of `pick` for a key of `kind`.
fn value_text(kind: &Kind, pick: &Pick) -> String {
    match pick {
        Pick::Edge(i) => EDGES[i % EDGES.len()].to_string(),
        Pick::Invalid(i) => INVALID[i % INVALID.len()].to_string(),
        Pick::Valid(factor) => match kind {
            Kind::Number(x) if x.fract() == 0.0 && x.abs() < 1e6 && *factor >= 1.0 => {
                format!("{}", (x * factor).round())
            }
            Kind::Number(x) if *x == 0.0 => yaml_number(factor - 0.5),
            Kind::Number(x) => yaml_number(x * factor),
            Kind::Bool(b) => format!("{}", *b != (*factor > 1.25)),
            Kind::Word(words) => {
                let i = ((factor - 0.5) / 1.5 * words.len() as f64) as usize;
                words[i.min(words.len() - 1)].clone()
            }
            Kind::Text => format!("\"case {factor}\""),
            Kind::Numbers(xs) => format!(
                "[{}]",
                xs.iter()
                    .map(|x| yaml_number(x * factor))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        },
    }
}

fn pick() -> impl Strategy<Value = Pick> {
    prop_oneof![
        8 => (0.5f64..2.0).prop_map(Pick::Valid),
        2 => any::<usize>().prop_map(Pick::Edge),
        2 => any::<usize>().prop_map(Pick::Invalid),
    ]
}

/// Something wrong with the file itself rather than a value.
#[derive(Clone, Debug)]
enum Damage {
    None,
    /// A key of the schema with a typo.
    UnknownKey(usize),
    /// A key written twice with different values.
    DuplicatedKey(usize),
    /// A group nested this deep.
    DeepNesting(usize),
    /// A byte that is not UTF-8 inside a value.
    NotUtf8,
    /// A stray line that is not YAML.
    NotYaml,
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        12 => Just(Damage::None),
        1 => any::<usize>().prop_map(Damage::UnknownKey),
        1 => any::<usize>().prop_map(Damage::DuplicatedKey),
        1 => prop_oneof![Just(3usize), Just(40), Just(70), Just(1000)].prop_map(Damage::DeepNesting),
        1 => Just(Damage::NotUtf8),
        1 => Just(Damage::NotYaml),
    ]
}

#[derive(Clone, Debug)]
struct Case {
    preset: &'static str,
    scenario: &'static str,
    /// Switch the disturbance to this profile (with valid keys) before the changes.
    profile: Option<usize>,
    /// (key index, value, as an override rather than in the file)
    changes: Vec<(usize, Pick, bool)>,
    damage: Damage,
}

fn case() -> impl Strategy<Value = Case> {
    (
        prop_oneof![Just("paper"), Just("nonlinear-12v")],
        prop_oneof![Just("paper-impulse"), Just("initial-tilt"), Just("quiet")],
        prop::option::of(0usize..5),
        prop::collection::vec((any::<usize>(), pick(), any::<bool>()), 0..7),
        damage(),
    )
        .prop_map(|(preset, scenario, profile, changes, damage)| Case {
            preset,
            scenario,
            profile,
            changes,
            damage,
        })
}

/// The parameter file and overrides of a case.
fn render(case: &Case, schema: &[(String, Kind)]) -> (Vec<u8>, Vec<String>) {
    let mut file: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut line = |key: &str, value: String| {
        let (node, rest) = key.split_once('.').unwrap();
        file.entry(node.to_string())
            .or_default()
            .push(format!("    {rest}: {value}"));
    };
    // keep runs short whatever the scenario says
    line("balancebot.duration_s", "0.05".into());
    if let Some(p) = case.profile {
        let profile = [
            ProfileKind::Pulse,
            ProfileKind::Step,
            ProfileKind::Ramp,
            ProfileKind::PulseTrain,
            ProfileKind::RandomPushes,
        ][p];
        line("disturbance.profile", profile.name().into());
        for key in profile.keys() {
            let full = format!("disturbance.{key}");
            if let Some((_, kind)) = schema.iter().find(|(k, _)| *k == full) {
                line(&full, value_text(kind, &Pick::Valid(1.0)));
            }
        }
    }
    let mut overrides = Vec::new();
    for (index, pick, as_override) in &case.changes {
        let (key, kind) = &schema[index % schema.len()];
        let value = value_text(kind, pick);
        if *as_override {
            overrides.push(format!("{key}:={value}"));
        } else {
            line(key, value);
        }
    }
    match &case.damage {
        Damage::UnknownKey(i) => {
            let (key, kind) = &schema[i % schema.len()];
            line(&format!("{key}x"), value_text(kind, &Pick::Valid(1.0)));
        }
        Damage::DuplicatedKey(i) => {
            let (key, kind) = &schema[i % schema.len()];
            line(key, value_text(kind, &Pick::Valid(1.0)));
            line(key, value_text(kind, &Pick::Valid(1.5)));
        }
        Damage::DeepNesting(depth) => {
            line(
                &format!("controller.{}", vec!["g"; *depth].join(".")),
                "1".into(),
            );
        }
        _ => {}
    }
    let mut text = String::new();
    for (node, lines) in &file {
        text.push_str(&format!("{node}:\n  ros__parameters:\n"));
        for l in lines {
            text.push_str(l);
            text.push('\n');
        }
    }
    let mut bytes = text.into_bytes();
    match case.damage {
        Damage::NotUtf8 => {
            bytes.extend_from_slice(b"plant_sim:\n  ros__parameters:\n    model: non\xfflinear\n")
        }
        Damage::NotYaml => bytes.extend_from_slice(b"controller: [unclosed\n"),
        _ => {}
    }
    (bytes, overrides)
}

// --- the property -------------------------------------------------------------------------------

/// How cases ended.
#[derive(Default, Debug)]
struct Tally {
    cases: u64,
    accepted: u64,
    runs: u64,
    /// Refused by load, by the first word after the key (`must`, `unknown`, …).
    refused: BTreeMap<String, u64>,
    /// A run that failed with an error (never a panic) — by controller.
    run_errors: BTreeMap<String, u64>,
    /// Accepted runs whose trajectory left the finite numbers (by the keys the case changed).
    non_finite: BTreeMap<String, u64>,
    /// Values far outside any sensible range (huge, tiny, an invalid pick) that were accepted,
    /// by `key=value`: what a key's validation lets through.
    accepted_absurd: BTreeMap<String, u64>,
    slowest: Duration,
    peak_bytes: usize,
}

static TALLY: Mutex<Option<Tally>> = Mutex::new(None);

/// One line, and a key or the file named.
fn check_refusal(error: &str, file: &str) -> Result<String, TestCaseError> {
    prop_assert!(!error.contains('\n') && !error.contains('\r'), "{error:?}");
    if let Some(at) = error.find("parameter '") {
        let rest = &error[at + "parameter '".len()..];
        let after = rest.split_once("': ").map(|(_, a)| a).unwrap_or(rest);
        return Ok(after.split_whitespace().next().unwrap_or("?").to_string());
    }
    prop_assert!(
        error.starts_with(&format!("{file}: "))
            && [
                "not valid YAML",
                "cannot read parameter file",
                "must hold exactly one key",
                "must map"
            ]
            .iter()
            .any(|w| error.contains(w)),
        "neither a key nor the file named: {error}"
    );
    Ok("(file)".to_string())
}

fn run_case(case: &Case, schema: &[(String, Kind)]) -> Result<(), TestCaseError> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("case.yaml");
    let (bytes, overrides) = render(case, schema);
    std::fs::write(&path, &bytes).unwrap();
    let file = path.display().to_string();
    let base = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(base));
    let started = Instant::now();
    let loaded = setup::load(&Choices {
        preset: Some(case.preset.into()),
        scenario: Some(case.scenario.into()),
        params_files: vec![path.clone()],
        overrides,
        ..Choices::default()
    });
    let mut tally = TALLY.lock().unwrap();
    let tally = tally.get_or_insert_with(Tally::default);
    tally.cases += 1;
    match loaded {
        Err(error) => {
            let reason = check_refusal(&error.to_string(), &file)?;
            *tally.refused.entry(reason).or_default() += 1;
        }
        Ok(mut setup) => {
            tally.accepted += 1;
            for (index, pick, _) in &case.changes {
                let (key, kind) = &schema[index % schema.len()];
                let text = value_text(kind, pick);
                let absurd = match pick {
                    Pick::Invalid(_) => true,
                    Pick::Edge(_) => [
                        "1.0e-9",
                        "2.2250738585072014e-308",
                        "1.7976931348623157e308",
                        "1000000",
                    ]
                    .contains(&text.as_str()),
                    Pick::Valid(_) => false,
                };
                if absurd {
                    *tally
                        .accepted_absurd
                        .entry(format!("{key}={text}"))
                        .or_default() += 1;
                }
            }
            setup.run.duration_s = setup.run.duration_s.min(RUN_CAP_S);
            for strategy in controller::registry::strategies() {
                tally.runs += 1;
                match scenario::execute(&setup, Some(strategy), None) {
                    Ok(run) => {
                        prop_assert!(!run.trajectory.samples.is_empty());
                        let finite = run.trajectory.samples.iter().all(|s| {
                            s.state.tilt_rad.is_finite() && s.state.position_m.is_finite()
                        });
                        if !finite {
                            let keys: Vec<String> = case
                                .changes
                                .iter()
                                .map(|(i, pick, _)| {
                                    let (key, kind) = &schema[i % schema.len()];
                                    format!("{key}={}", value_text(kind, pick))
                                })
                                .collect();
                            *tally
                                .non_finite
                                .entry(format!("{strategy}: {}", keys.join(" ")))
                                .or_default() += 1;
                        }
                    }
                    Err(error) => {
                        check_refusal(&error, &file)?;
                        *tally.run_errors.entry(strategy.to_string()).or_default() += 1;
                    }
                }
            }
        }
    }
    let elapsed = started.elapsed();
    let peak = PEAK.with(Cell::get) - base;
    tally.slowest = tally.slowest.max(elapsed);
    tally.peak_bytes = tally.peak_bytes.max(peak);
    prop_assert!(elapsed < CASE_TIME_LIMIT, "{elapsed:?}");
    prop_assert!(peak < CASE_MEMORY_LIMIT, "{peak} bytes");
    Ok(())
}

#[test]
fn every_configuration_is_refused_in_one_line_or_runs() {
    let schema = schema();
    // the real schema, every key: the plant's, each registered controller's, every profile's
    for key in [
        "plant_sim.robot.pendulum_mass_kg",
        "plant_sim.initial_state.tilt_rad",
        "controller.lqr.q_diagonal",
        "controller.smc.boundary_layer",
        "controller.flc.rules",
        "disturbance.mean_interval_s",
        "balancebot.duration_s",
    ] {
        assert!(
            schema.iter().any(|(k, _)| k == key),
            "{key} missing from the schema"
        );
    }
    let cases = std::env::var("CAMPAIGN_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(DEFAULT_CASES);
    let started = Instant::now();
    let mut runner = TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    });
    let result = runner.run(&case(), |case| run_case(&case, &schema));
    let tally = TALLY.lock().unwrap().take().unwrap_or_default();
    eprintln!(
        "{} keys; {} cases in {:.1} s: {} accepted ({} runs, {} failed in one line), refused {:?}; slowest case {:?}, peak heap {} KB",
        schema.len(),
        tally.cases,
        started.elapsed().as_secs_f64(),
        tally.accepted,
        tally.runs,
        tally.run_errors.values().sum::<u64>(),
        tally.refused,
        tally.slowest,
        tally.peak_bytes / 1024
    );
    for (what, count) in &tally.non_finite {
        eprintln!("accepted, but the trajectory left the finite numbers ({count}×): {what}");
    }
    if std::env::var("CAMPAIGN_LIST_ACCEPTED").is_ok() {
        for (what, count) in &tally.accepted_absurd {
            eprintln!("accepted ({count}×): {what}");
        }
    }
    if let Err(error) = result {
        panic!("{error}");
    }
    // the generator reaches both outcomes, and refusals of several kinds
    assert!(tally.accepted > 0 && tally.refused.len() > 3, "{tally:?}");
}
