//! The `params_load` fuzz target in bounded time, as CI runs it: the built-in parameter files,
//! the committed seeds and every input a fuzzer crashed on (fuzz/{seeds,regressions}/params_load),
//! and proptest over bytes and over structured parameter files (deep nesting, duplicated and
//! dotted keys, tags, anchors, non-finite numbers). Same checks as `cargo fuzz`
//! (tests/fuzz_harness). The long runs and their figures: BENCHMARKS.md, "Fuzzing".

mod fuzz_harness;

use fuzz_harness as harness;
use params::ParameterSet;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|entries| entries.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    out.sort();
    out
}

#[test]
fn built_in_files_seeds_and_regressions() {
    let mut inputs = vec![repo().join("config/robot.yaml")];
    inputs.extend(files_in(&repo().join("config/presets")));
    inputs.extend(files_in(&repo().join("config/scenarios")));
    for kind in ["seeds", "regressions"] {
        inputs.extend(files_in(
            &repo().join("fuzz").join(kind).join("params_load"),
        ));
    }
    assert!(inputs.len() >= 6);
    for path in inputs {
        eprintln!("{}", path.display());
        harness::load(&std::fs::read(&path).unwrap());
    }
}

#[test]
fn a_file_that_is_not_utf8_is_refused_in_one_line() {
    let dir = std::env::temp_dir().join(format!("params-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("latin1.yaml");
    std::fs::write(
        &path,
        b"controller:\n  ros__parameters:\n    name: caf\xe9\n",
    )
    .unwrap();
    let error = ParameterSet::new()
        .load_file(&path)
        .unwrap_err()
        .to_string();
    assert!(
        error.starts_with(&format!("{}: ", path.display())),
        "{error}"
    );
    assert!(error.contains("UTF-8") && !error.contains('\n'), "{error}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// A YAML scalar of any kind a user might type (or a fuzzer might).
fn scalar() -> impl Strategy<Value = String> {
    prop_oneof![
        Just(".nan".to_string()),
        Just(".inf".to_string()),
        Just("-.inf".to_string()),
        Just("1e309".to_string()),
        Just("~".to_string()),
        Just("null".to_string()),
        Just("!!binary aGk=".to_string()),
        Just("!custom 3".to_string()),
        Just("*anchor".to_string()),
        Just("&anchor 1".to_string()),
        Just("''".to_string()),
        Just("\"a\\nb\"".to_string()),
        Just("0x1F".to_string()),
        Just("[1, [2]]".to_string()),
        Just("{a: 1}".to_string()),
        any::<f64>().prop_map(|x| format!("{x}")),
        any::<i64>().prop_map(|x| format!("{x}")),
        any::<bool>().prop_map(|x| format!("{x}")),
        "[a-z_.]{0,12}",
        "\\PC{0,8}",
    ]
}

/// A key: plain, dotted, empty, quoted with odd characters, numeric.
fn key() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => "[a-z_]{1,8}",
        1 => "[a-z]{1,3}(\\.[a-z]{1,3}){1,4}",
        1 => Just("\"\"".to_string()),
        1 => Just("\"a\\rb\"".to_string()),
        1 => Just("\"a\\nb\"".to_string()),
        1 => Just("\".\"".to_string()),
        1 => Just("\"..x\"".to_string()),
        1 => any::<u16>().prop_map(|n| n.to_string()),
        1 => Just("? [1]".to_string()),
    ]
}

/// A nested mapping `depth` levels deep, in block style, with duplicated keys now and then.
fn section(depth: u32) -> impl Strategy<Value = String> {
    let leaf = prop::collection::vec((key(), scalar()), 1..5).prop_map(|pairs| {
        pairs
            .iter()
            .map(|(k, v)| format!("{k}: {v}\n"))
            .collect::<String>()
    });
    leaf.prop_recursive(depth, 32, 4, |inner| {
        prop::collection::vec((key(), inner), 1..4).prop_map(|children| {
            children
                .iter()
                .map(|(k, body)| {
                    let indented: String = body.lines().map(|l| format!("  {l}\n")).collect();
                    format!("{k}:\n{indented}")
                })
                .collect::<String>()
        })
    })
}

fn node_file() -> impl Strategy<Value = String> {
    (
        prop_oneof![
            Just("controller"),
            Just("/controller"),
            Just("/**"),
            Just("plant_sim"),
            Just("\"\""),
        ],
        section(5),
        prop::option::of(section(2)),
    )
        .prop_map(|(node, body, extra)| {
            let indented: String = body.lines().map(|l| format!("    {l}\n")).collect();
            let mut text = format!("{node}:\n  ros__parameters:\n{indented}");
            if let Some(extra) = extra {
                let indented: String = extra.lines().map(|l| format!("    {l}\n")).collect();
                text.push_str(&format!("balancebot:\n  ros__parameters:\n{indented}"));
            }
            text
        })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 1500,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn structured_files_never_crash(text in node_file(), overrides in prop::collection::vec((key(), scalar()), 0..4)) {
        let mut data = text.into_bytes();
        data.push(0);
        for (k, v) in overrides {
            data.extend_from_slice(format!("controller.{k}:={v}\n").as_bytes());
        }
        harness::load(&data);
    }

    #[test]
    fn bytes_never_crash(data in prop::collection::vec(any::<u8>(), 0..256)) {
        harness::load(&data);
    }
}

/// Deeply nested YAML, flow and block: refused in one line or read, never a stack overflow.
#[test]
fn deep_nesting_is_refused_or_read() {
    for depth in [10, 100, 1_000, 100_000] {
        let flow = format!(
            "controller:\n  ros__parameters:\n    a: {}1{}\n",
            "[".repeat(depth),
            "]".repeat(depth)
        );
        harness::load(flow.as_bytes());
        let flow = format!(
            "controller:\n  ros__parameters:\n    a: {}1{}\n",
            "{b: ".repeat(depth),
            "}".repeat(depth)
        );
        harness::load(flow.as_bytes());
    }
}

/// A dotted key of 100 000 parts (a file's `a.a.a…: 1`, an override `-p controller.a.a…:=1`):
/// a group per part, one recursion each when the keys are assembled into a section.
#[test]
fn very_long_dotted_keys_are_refused_or_read() {
    let key = vec!["a"; 100_000].join(".");
    harness::load(format!("controller:\n  ros__parameters:\n    ? {key}\n    : 1\n").as_bytes());
    harness::load(
        format!("controller:\n  ros__parameters:\n    x: 1\n\0controller.{key}:=1\n").as_bytes(),
    );
}

/// Billion laughs: anchors that expand exponentially.
#[test]
fn alias_bombs_are_refused() {
    let mut text = String::from(
        "controller:\n  ros__parameters:\n    a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n",
    );
    for i in 1..12 {
        let refs = vec![format!("*a{}", i - 1); 10].join(", ");
        text.push_str(&format!("    a{i}: &a{i} [{refs}]\n"));
    }
    let started = std::time::Instant::now();
    harness::load(text.as_bytes());
    assert!(started.elapsed().as_secs() < 10, "{:?}", started.elapsed());
}

// --- Regressions: each input that broke the loader, as a test of its own -------------------

fn load_error(text: &str) -> String {
    ParameterSet::new()
        .load_str(text, "x.yaml")
        .unwrap_err()
        .to_string()
}

/// Found by `structured_files_never_crash`: a key holding a line break (`"a\nb": 1`) was
/// quoted into the error, which then spanned two lines. Control characters are shown escaped.
#[test]
fn errors_with_line_breaks_in_keys_stay_on_one_line() {
    let text = "controller:\n  ros__parameters:\n    \"a\\nb\": .nan\n";
    let error = load_error(text);
    assert!(error.contains("'controller.a\\nb'"), "{error}");
    assert!(!error.contains('\n'), "{error:?}");
    let mut set = ParameterSet::new();
    set.load_str(
        "controller:\n  ros__parameters:\n    \"k\\r\": 1\n",
        "y.yaml",
    )
    .unwrap();
    let error = set.read::<harness::Untyped>("controller", "k").map(drop);
    assert!(error.is_ok());
}

/// Found by `very_long_dotted_keys_are_refused_or_read`: a key of 100 000 dotted parts
/// overflowed the stack (one recursion per part when the section was assembled).
#[test]
fn a_key_of_too_many_parts_is_refused() {
    let key = vec!["a"; 100_000].join(".");
    // YAML's explicit-key syntax has no length limit (an implicit key stops at 1024 characters)
    let error = load_error(&format!(
        "controller:\n  ros__parameters:\n    ? {key}\n    : 1\n"
    ));
    assert!(
        error.contains("nests 100000 levels deep; at most 64"),
        "{error}"
    );
    let short = vec!["a"; 500].join(".");
    let error = load_error(&format!(
        "controller:\n  ros__parameters:\n    {short}: 1\n"
    ));
    assert!(error.contains("nests 500 levels deep"), "{error}");
    let error = ParameterSet::new()
        .set_override("controller", &key, "1")
        .unwrap_err()
        .to_string();
    assert!(error.contains("nests 100000 levels deep"), "{error}");
    assert!(error.len() < 200, "{error}");
}

/// Found by `deep_nesting_is_refused_or_read` (over a minute): YAML nested 100 000 brackets
/// deep took serde_yaml_ng (libyaml) quadratic time before its recursion limit said no; such
/// nesting is refused before parsing now.
#[test]
fn deeply_nested_yaml_is_refused_at_once() {
    let started = std::time::Instant::now();
    for (open, close) in [("[", "]"), ("{b: ", "}")] {
        let text = format!(
            "controller:\n  ros__parameters:\n    a: {}1{}\n",
            open.repeat(100_000),
            close.repeat(100_000)
        );
        let error = load_error(&text);
        assert!(
            error.contains("nests deeper than 64 levels at line 3"),
            "{error}"
        );
    }
    assert!(started.elapsed().as_secs() < 5, "{:?}", started.elapsed());
    // quoted brackets and comments are not nesting
    let quoted = format!(
        "controller:\n  ros__parameters:\n    a: \"{}\"  # {}\n    b: '{}'\n",
        "[".repeat(100),
        "{".repeat(100),
        "[".repeat(100)
    );
    ParameterSet::new().load_str(&quoted, "q.yaml").unwrap();
}

/// Found by the dump round trip of `structured_files_never_crash`: keys with an empty part
/// (`""`, `a..b`, `.a`) were accepted, and their dump read back as other keys.
#[test]
fn keys_with_empty_parts_are_refused() {
    for key in ["\"\"", "\"a..b\"", "\".a\"", "\"a.\""] {
        let error = load_error(&format!("controller:\n  ros__parameters:\n    {key}: 1\n"));
        assert!(error.contains("has an empty name part"), "{key}: {error}");
    }
    let error = ParameterSet::new()
        .set_override("controller", "pd..kp", "1")
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("'controller.pd..kp': has an empty name part"),
        "{error}"
    );
}

/// Found by the same round trip: `a: 1` beside `a.b: 2` is a value and a group of one name,
/// which a parameter-file dump (what the launcher hands a node) cannot hold, so one of them
/// vanished on the way. In one file that is an error; a later file or override replaces.
#[test]
fn a_value_and_a_group_of_one_name() {
    let error = load_error("controller:\n  ros__parameters:\n    a: 1\n    a.b: 2\n");
    assert!(
        error.contains("'controller.a': is set both as a value and as a group (`a.b`)"),
        "{error}"
    );
    let mut set = ParameterSet::new();
    set.load_str(
        "controller:\n  ros__parameters:\n    a: {b: 2, c: 3}\n",
        "one.yaml",
    )
    .unwrap();
    set.set_override("controller", "a", "1").unwrap();
    assert_eq!(set.keys("controller"), ["a"]);
    set.load_str("controller:\n  ros__parameters:\n    a.b: 4\n", "two.yaml")
        .unwrap();
    assert_eq!(set.keys("controller"), ["a.b"]);
    let mut set = ParameterSet::new();
    set.load_str(
        "/**:\n  ros__parameters:\n    a: 1\ncontroller:\n  ros__parameters:\n    a.b: 2\n",
        "w.yaml",
    )
    .unwrap();
    assert_eq!(set.keys("controller"), ["a.b"]);
    harness::load(
        b"/**:\n  ros__parameters:\n    a: 1\ncontroller:\n  ros__parameters:\n    a.b: 2\n",
    );
}

/// Found by `cargo fuzz run params_load` (fuzz/regressions/params_load/dump-with-empty-key): a
/// scalar where the parameters belong (`ros__parameters: in`) became a parameter with an empty
/// name, whose dump no longer loaded.
#[test]
fn ros_parameters_must_be_a_mapping() {
    for body in ["in", "3", "[1, 2]"] {
        let error = load_error(&format!("plant_sim:\n  ros__parameters: {body}\n"));
        assert!(
            error
                .contains("node 'plant_sim': `ros__parameters` must map parameter names to values"),
            "{body}: {error}"
        );
    }
    let mut set = ParameterSet::new();
    set.load_str("plant_sim:\n  ros__parameters:\n", "empty.yaml")
        .unwrap();
    assert!(set.keys("plant_sim").is_empty());
}
