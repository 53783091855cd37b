//! Records an in-process run as a rosbag2 bag: /state, /voltage_command and /disturbance as CDR
//! messages stamped with sim time, and the run's provenance as MCAP metadata.
//!
//! The schema texts and encoders here are the project's own message types until the msgs crate
//! provides them (then these should come from there).

use crate::runner::Sample;
use crate::scenario::Run;
use crate::setup::Setup;
use rosbag::cdr::CdrWriter;
use rosbag::qos::Qos;
use rosbag::{BagSummary, BagWriter, TopicSpec, WriterOptions};
use std::collections::BTreeMap;
use std::path::Path;

const SEPARATOR: &str =
    "================================================================================";
const HEADER_DEPENDENCIES: &str = "MSG: std_msgs/Header\n\
# Standard metadata for higher-level stamped data types.\n\
builtin_interfaces/Time stamp\n\
string frame_id\n\
================================================================================\n\
MSG: builtin_interfaces/Time\n\
int32 sec\n\
uint32 nanosec\n";

/// `balancebot_msgs/msg/StateEstimate` with its dependencies.
pub fn state_estimate_schema() -> String {
    format!(
        "std_msgs/Header header\nfloat64 position\nfloat64 velocity\nfloat64 tilt\nfloat64 tilt_rate\n{SEPARATOR}\n{HEADER_DEPENDENCIES}"
    )
}

/// `balancebot_msgs/msg/VoltageCommand` with its dependencies.
pub fn voltage_command_schema() -> String {
    format!(
        "std_msgs/Header header\nfloat64 voltage\nbool saturated\n{SEPARATOR}\n{HEADER_DEPENDENCIES}"
    )
}

/// `std_msgs/msg/Float64`, used for /disturbance.
pub const FLOAT64_SCHEMA: &str = "float64 data\n";

fn header(writer: &mut CdrWriter, stamp_ns: i64, frame_id: &str) {
    writer.time(stamp_ns).string(frame_id);
}

/// CDR of a StateEstimate.
pub fn encode_state(stamp_ns: i64, sample: &Sample) -> Vec<u8> {
    let mut writer = CdrWriter::new();
    header(&mut writer, stamp_ns, "base_link");
    let s = &sample.state;
    writer
        .f64(s.position_m)
        .f64(s.velocity_m_s)
        .f64(s.tilt_rad)
        .f64(s.tilt_rate_rad_s);
    writer.into_bytes()
}

/// CDR of a VoltageCommand.
pub fn encode_voltage(stamp_ns: i64, voltage_v: f64, saturated: bool) -> Vec<u8> {
    let mut writer = CdrWriter::new();
    header(&mut writer, stamp_ns, "base_link");
    writer.f64(voltage_v).bool(saturated);
    writer.into_bytes()
}

/// CDR of a Float64.
pub fn encode_float64(value: f64) -> Vec<u8> {
    let mut writer = CdrWriter::new();
    writer.f64(value);
    writer.into_bytes()
}

/// Provenance entries of a run.
pub fn provenance(setup: &Setup, run: &Run, scenario: &str) -> BTreeMap<String, String> {
    let mut entries = BTreeMap::new();
    entries.insert("controller".into(), run.label().to_string());
    entries.insert("scenario".into(), scenario.to_string());
    entries.insert(
        "software_version".into(),
        env!("CARGO_PKG_VERSION").to_string(),
    );
    entries.insert(
        "plant_model".into(),
        crate::setup::model_name(setup.plant.model).to_string(),
    );
    entries.insert(
        "disturbance_onset_s".into(),
        run.disturbance_onset_s.to_string(),
    );
    entries.insert("duration_s".into(), setup.run.duration_s.to_string());
    if let Ok(revision) = std::env::var("BALANCEBOT_GIT_REVISION") {
        entries.insert("git_revision".into(), revision);
    }
    entries.insert("plant_parameters".into(), format!("{:?}", setup.plant));
    entries.insert(
        "controller_config".into(),
        format!("{:?}", setup.controller),
    );
    entries
}

/// Writes the run as the bag folder `directory` (log time = sim time from 0).
pub fn record_run(
    directory: &Path,
    setup: &Setup,
    run: &Run,
    scenario: &str,
) -> Result<BagSummary, String> {
    let entries = provenance(setup, run, scenario);
    let options = WriterOptions {
        custom_data: entries
            .iter()
            .filter(|(k, _)| ["controller", "scenario", "software_version"].contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
        ..WriterOptions::default()
    };
    let fail = |e: rosbag::BagError| e.to_string();
    let mut writer = BagWriter::create(directory, options).map_err(fail)?;
    let spec = |name: &str, type_name: &str, schema: &str| {
        TopicSpec::new(name, type_name, schema, &[Qos::reliable()])
    };
    let state = writer
        .add_topic(spec(
            "/state",
            "balancebot_msgs/msg/StateEstimate",
            &state_estimate_schema(),
        )?)
        .map_err(fail)?;
    let voltage = writer
        .add_topic(spec(
            "/voltage_command",
            "balancebot_msgs/msg/VoltageCommand",
            &voltage_command_schema(),
        )?)
        .map_err(fail)?;
    let disturbance = writer
        .add_topic(spec(
            "/disturbance",
            "std_msgs/msg/Float64",
            FLOAT64_SCHEMA,
        )?)
        .map_err(fail)?;
    writer.add_metadata("balancebot", entries).map_err(fail)?;
    let limit = setup.plant.voltage_limit();
    for sample in &run.trajectory.samples {
        let stamp_ns = (sample.time_s * 1e9).round() as i64;
        let time = stamp_ns.max(0) as u64;
        writer
            .write(state, time, time, &encode_state(stamp_ns, sample))
            .map_err(fail)?;
        let saturated = sample.plant_saturated
            || limit.is_some_and(|l| sample.applied_voltage_v.abs() >= l * (1.0 - 1e-9));
        writer
            .write(
                voltage,
                time,
                time,
                &encode_voltage(stamp_ns, sample.applied_voltage_v, saturated),
            )
            .map_err(fail)?;
        writer
            .write(disturbance, time, time, &encode_float64(sample.disturbance))
            .map_err(fail)?;
    }
    writer.finish().map_err(fail)
}
