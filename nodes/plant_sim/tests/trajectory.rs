//! The CSV reader behind `sim --input-csv` and `Trajectory::from_csv`: its errors quote the
//! input, and a quoted control character must not break the message's one line (found by the
//! `input_csv` fuzz target: a lone CR inside the header, fuzz/regressions/input_csv).

use plant_sim::trajectory::read_csv_columns;

#[test]
fn control_characters_in_the_input_are_escaped_in_the_error() {
    for (text, expected) in [
        ("\u{e}\rt,voltage\n0,1\n", "(columns: \\u{e}\\rt, voltage)"),
        ("t,voltage\n0\r1,1\n", "`t` is not a number: '0\\r1'"),
    ] {
        let error = read_csv_columns(text, "in.csv", &["t", "voltage"]).unwrap_err();
        assert!(!error.contains(['\r', '\n']), "{error:?}");
        assert!(error.contains(expected), "{error}");
    }
}

#[test]
fn a_long_value_is_cut_in_the_error() {
    let text = format!("t,voltage\n{},1\n", "x".repeat(10_000));
    let error = read_csv_columns(&text, "in.csv", &["t", "voltage"]).unwrap_err();
    assert!(error.len() < 200, "{}", error.len());
    assert!(error.ends_with("…'"), "{error}");
}

#[test]
fn unicode_column_names_are_quoted_as_they_are() {
    let error = read_csv_columns("zeit,spannung_ä\n0,1\n", "in.csv", &["t"]).unwrap_err();
    assert!(error.contains("(columns: zeit, spannung_ä)"), "{error}");
}
