//! Records an in-process run as a rosbag2 bag: /state, /voltage_command and /disturbance as the
//! nodes publish them over DDS (same types, schemas and CDR bytes), stamped with sim time, and
//! the run's provenance as MCAP metadata.

use crate::runner::Sample;
use crate::scenario::Run;
use crate::setup::Setup;
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::std_msgs::Header;
use balancebot_msgs::topics::{self, QosClass};
use balancebot_msgs::{AppliedDisturbance, RosMessage, StateEstimate, VoltageCommand, cdr};
use disturbance::Injection;
use rosbag::qos::Qos;
use rosbag::{BagSummary, BagWriter, TopicId, TopicSpec, WriterOptions};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The frame plant_sim and the disturbance node stamp their messages in (the controller's
/// commands carry none).
const BODY_FRAME: &str = topics::STATE_FRAME;

fn header(stamp_ns: i64, frame_id: &str) -> Result<Header, String> {
    let stamp = Time::from_nanos(stamp_ns)
        .ok_or_else(|| format!("sample time {stamp_ns} ns does not fit a ROS 2 time stamp"))?;
    Ok(Header::new(stamp, frame_id))
}

fn encode<T: Serialize>(message: &T) -> Result<Vec<u8>, String> {
    cdr::encode(message).map_err(|e| e.to_string())
}

/// The `/state` message of a sample, as plant_sim publishes it.
pub fn state_message(stamp_ns: i64, sample: &Sample) -> Result<StateEstimate, String> {
    let s = &sample.state;
    Ok(StateEstimate {
        header: header(stamp_ns, BODY_FRAME)?,
        position: s.position_m,
        velocity: s.velocity_m_s,
        tilt: s.tilt_rad,
        tilt_rate: s.tilt_rate_rad_s,
    })
}

/// The `/voltage_command` message of a sample, as the controller publishes it: its own output
/// (before the disturbance and the plant's limit) and whether its own limit clipped it.
pub fn voltage_message(stamp_ns: i64, sample: &Sample) -> Result<VoltageCommand, String> {
    Ok(VoltageCommand {
        header: header(stamp_ns, "")?,
        voltage: sample.commanded_voltage_v,
        saturated: sample.controller_saturated,
    })
}

/// The parameter-file spelling of an injection point (the disturbance node's `injection` field).
fn injection_name(injection: Injection) -> &'static str {
    match injection {
        Injection::BodyForce => "body-force",
        Injection::PitchTorque => "pitch-torque",
        Injection::Voltage => "voltage",
        Injection::PositionOffset => "position-offset",
    }
}

/// The `/disturbance` message of a sample, as the disturbance node publishes it: the profile's
/// value and its split over the injection points.
pub fn disturbance_message(
    stamp_ns: i64,
    setup: &Setup,
    sample: &Sample,
) -> Result<AppliedDisturbance, String> {
    let (profile, injection) = setup
        .disturbance
        .as_ref()
        .map_or(("none", Injection::default()), |d| {
            (d.profile.name(), d.injection)
        });
    let injected = injection.inject(sample.disturbance);
    Ok(AppliedDisturbance {
        header: header(stamp_ns, BODY_FRAME)?,
        profile: profile.to_string(),
        injection: injection_name(injection).to_string(),
        value: sample.disturbance,
        body_force: injected.input.body_force_n,
        pitch_torque: injected.input.pitch_torque_n_m,
        voltage: injected.input.voltage_v,
        position_offset: injected.position_reference_offset_m,
    })
}

/// Provenance entries of a run.
pub fn provenance(setup: &Setup, run: &Run, scenario: &str) -> BTreeMap<String, String> {
    provenance_of(setup, run.label(), run.disturbance_onset_s, scenario)
}

/// Provenance entries of the run of `controller` (a label, `open-loop` included).
fn provenance_of(
    setup: &Setup,
    controller: &str,
    disturbance_onset_s: f64,
    scenario: &str,
) -> BTreeMap<String, String> {
    let mut entries = BTreeMap::new();
    entries.insert("controller".into(), controller.to_string());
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
        disturbance_onset_s.to_string(),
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

/// The bag topic of `name` carrying `T`, with the complete schema the recorder stores for it.
/// The bag topic of contract topic `name` with type `T`: the offered QoS the nodes' publishers
/// have (what the recorder writes).
fn topic_spec<T: RosMessage>(name: &str) -> Result<TopicSpec, String> {
    let schema = balancebot_msgs::ros2msg_schema(T::TYPE_NAME)
        .ok_or_else(|| format!("no ros2msg schema for {}", T::TYPE_NAME))?;
    let best_effort = topics::topic(name).is_some_and(|t| t.qos == QosClass::SensorData);
    let qos = if best_effort {
        Qos::best_effort()
    } else {
        Qos::reliable()
    };
    TopicSpec::new(&format!("/{name}"), T::TYPE_NAME, &schema, &[qos])
}

/// Writes the run as the bag folder `directory` (log time = sim time from 0).
pub fn record_run(
    directory: &Path,
    setup: &Setup,
    run: &Run,
    scenario: &str,
) -> Result<BagSummary, String> {
    let mut bag = RunBag::create(
        directory,
        setup,
        run.label(),
        run.disturbance_onset_s,
        scenario,
    )?;
    for sample in &run.trajectory.samples {
        bag.write(sample)?;
    }
    bag.finish()
}

/// A run's bag written sample by sample as the run goes ([`record_run`] of a run that keeps no
/// trajectory, `scenario::execute_streamed`).
pub struct RunBag<'a> {
    writer: BagWriter,
    setup: &'a Setup,
    state: TopicId,
    voltage: TopicId,
    disturbance: TopicId,
}

impl<'a> RunBag<'a> {
    /// Creates the bag folder `directory` of the run of `controller` (a label) in `setup`.
    pub fn create(
        directory: &Path,
        setup: &'a Setup,
        controller: &str,
        disturbance_onset_s: f64,
        scenario: &str,
    ) -> Result<RunBag<'a>, String> {
        let entries = provenance_of(setup, controller, disturbance_onset_s, scenario);
        let options = WriterOptions {
            custom_data: entries
                .iter()
                .filter(|(k, _)| {
                    ["controller", "scenario", "software_version"].contains(&k.as_str())
                })
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
            ..WriterOptions::default()
        };
        let fail = |e: rosbag::BagError| e.to_string();
        let mut writer = BagWriter::create(directory, options).map_err(fail)?;
        let state = writer
            .add_topic(topic_spec::<StateEstimate>(topics::STATE)?)
            .map_err(fail)?;
        let voltage = writer
            .add_topic(topic_spec::<VoltageCommand>(topics::VOLTAGE_COMMAND)?)
            .map_err(fail)?;
        let disturbance = writer
            .add_topic(topic_spec::<AppliedDisturbance>(topics::DISTURBANCE)?)
            .map_err(fail)?;
        writer.add_metadata("balancebot", entries).map_err(fail)?;
        Ok(RunBag {
            writer,
            setup,
            state,
            voltage,
            disturbance,
        })
    }

    /// Writes one sample: `/state`, `/voltage_command` and `/disturbance` at its sim time.
    pub fn write(&mut self, sample: &Sample) -> Result<(), String> {
        let fail = |e: rosbag::BagError| e.to_string();
        let stamp_ns = (sample.time_s * 1e9).round() as i64;
        let time = stamp_ns.max(0) as u64;
        let state_cdr = encode(&state_message(stamp_ns, sample)?)?;
        self.writer
            .write(self.state, time, time, &state_cdr)
            .map_err(fail)?;
        let voltage_cdr = encode(&voltage_message(stamp_ns, sample)?)?;
        self.writer
            .write(self.voltage, time, time, &voltage_cdr)
            .map_err(fail)?;
        let disturbance_cdr = encode(&disturbance_message(stamp_ns, self.setup, sample)?)?;
        self.writer
            .write(self.disturbance, time, time, &disturbance_cdr)
            .map_err(fail)
    }

    /// Closes the bag (summary, metadata.yaml).
    pub fn finish(self) -> Result<BagSummary, String> {
        self.writer.finish().map_err(|e| e.to_string())
    }
}
