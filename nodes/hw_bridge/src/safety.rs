//! Safety state machine of the bridge: arming, command and link watchdogs, tilt cutoff, voltage limit, fault reports.
//!
//! Pure: [`SafetySupervisor::handle`] takes a timestamped [`SafetyInput`] and returns what to
//! send to the motors *now* plus the actions and faults the event caused. The node calls it for
//! every event and at least once per control period ([`SafetyInput::Tick`]), since every
//! timeout is checked on every call. Rules:
//! - the motors are disarmed until an explicit [`SafetyInput::ArmRequest`] while the link is
//!   up, the estimator calibrated and the tilt within `arm_max_tilt_rad`; every disarm (tilt
//!   cutoff, link loss, stale estimate, MCU fault, operator) needs a new arm request;
//! - armed, the command is the controller's, clipped to `±voltage_limit_v`; no command for
//!   `command_timeout_s` gives zero (still armed: commands may resume);
//! - no valid frame for `link_timeout_s` disarms, reports, and asks for a reconnect, retried with
//!   exponential backoff from `reconnect_initial_backoff_s` to `reconnect_max_backoff_s`;
//! - a bad frame is reported and otherwise ignored: it never refreshes the link watchdog.
//!
//! Faults that persist (limiting, command timeout) are reported once at their onset.

use crate::protocol::{DisarmReason, FrameErrorKind, McuFaults};
use params::{ParamError, Validate, require_positive};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyConfig {
    /// Largest |tilt| at which an arm request is granted, rad.
    pub arm_max_tilt_rad: f64,
    /// |tilt| beyond which the motors are disarmed, rad.
    pub cutoff_tilt_rad: f64,
    /// Command age after which the output is zero, s.
    pub command_timeout_s: f64,
    /// Time without a valid frame after which the link is declared lost, s.
    pub link_timeout_s: f64,
    /// Tilt-estimate age after which an armed robot is disarmed, s.
    pub estimate_timeout_s: f64,
    /// Largest |voltage| sent to either wheel, V.
    pub voltage_limit_v: f64,
    pub reconnect_initial_backoff_s: f64,
    pub reconnect_max_backoff_s: f64,
    /// After arming, how long the MCU may still report "disarmed" before that is a fault, s.
    pub mcu_arm_grace_s: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            arm_max_tilt_rad: 0.15,
            // ~34°: the LQR cannot recover beyond roughly this lean with a 12 V limit
            cutoff_tilt_rad: 0.6,
            command_timeout_s: 0.05,
            link_timeout_s: 0.1,
            estimate_timeout_s: 0.05,
            voltage_limit_v: 12.0,
            reconnect_initial_backoff_s: 0.1,
            reconnect_max_backoff_s: 5.0,
            mcu_arm_grace_s: 0.2,
        }
    }
}

impl Validate for SafetyConfig {
    fn validate(&self) -> Result<(), ParamError> {
        require_positive("arm_max_tilt_rad", self.arm_max_tilt_rad)?;
        require_positive("cutoff_tilt_rad", self.cutoff_tilt_rad)?;
        if self.arm_max_tilt_rad >= self.cutoff_tilt_rad {
            return Err(ParamError::new(
                "arm_max_tilt_rad",
                format!(
                    "must be < cutoff_tilt_rad ({} ≥ {})",
                    self.arm_max_tilt_rad, self.cutoff_tilt_rad
                ),
            ));
        }
        require_positive("command_timeout_s", self.command_timeout_s)?;
        require_positive("link_timeout_s", self.link_timeout_s)?;
        require_positive("estimate_timeout_s", self.estimate_timeout_s)?;
        require_positive("voltage_limit_v", self.voltage_limit_v)?;
        require_positive(
            "reconnect_initial_backoff_s",
            self.reconnect_initial_backoff_s,
        )?;
        require_positive("reconnect_max_backoff_s", self.reconnect_max_backoff_s)?;
        if self.reconnect_max_backoff_s < self.reconnect_initial_backoff_s {
            return Err(ParamError::new(
                "reconnect_max_backoff_s",
                "must be ≥ reconnect_initial_backoff_s",
            ));
        }
        require_positive("mcu_arm_grace_s", self.mcu_arm_grace_s)
    }
}

/// Something that happened, as the node saw it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SafetyInput {
    /// Time passes (the control period's check).
    Tick,
    /// The serial port opened.
    LinkOpened,
    /// The serial port failed or closed (or a reconnect attempt failed).
    LinkClosed,
    /// A valid frame arrived from the MCU.
    FrameReceived,
    /// A bad frame was dropped.
    BadFrame(FrameErrorKind),
    /// The estimator finished calibrating (or was reset: `false`).
    EstimatorReady(bool),
    /// A new tilt estimate, rad.
    TiltEstimate {
        tilt_rad: f64,
    },
    /// The controller's output per wheel, V.
    Command {
        left_v: f64,
        right_v: f64,
    },
    /// The MCU's heartbeat: its arm state and active faults.
    McuStatus {
        armed: bool,
        faults: McuFaults,
    },
    ArmRequest,
    DisarmRequest,
}

/// Why an arm request was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ArmRefusal {
    LinkDown,
    NotCalibrated,
    NoTiltEstimate,
    NotUpright {
        tilt_rad: f64,
    },
    /// The MCU reports a fault that forbids arming.
    McuFault(McuFaults),
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    ArmRefused(ArmRefusal),
    TiltCutoff {
        tilt_rad: f64,
    },
    CommandTimeout,
    NonFiniteCommand,
    VoltageLimited {
        requested_v: f64,
    },
    LinkTimeout,
    LinkClosed,
    EstimateStale,
    BadFrame(FrameErrorKind),
    /// Newly raised MCU fault bits.
    McuFault(McuFaults),
    /// The MCU reports disarmed while the bridge believes it armed.
    McuDisarmed,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultEvent {
    pub time_s: f64,
    pub fault: Fault,
}

/// What the node must do besides sending the command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    SendArm,
    SendDisarm(DisarmReason),
    /// Close the port (if open) and try to open it again.
    Reconnect {
        attempt: u32,
    },
}

/// Per-wheel voltage, V.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WheelVoltages {
    pub left_v: f64,
    pub right_v: f64,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct SafetyOutput {
    /// What to send to the motors now: zero unless armed with a fresh command.
    pub command: WheelVoltages,
    pub armed: bool,
    pub actions: Vec<Action>,
    pub faults: Vec<FaultEvent>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LinkState {
    /// Waiting until `retry_at_s` for the next reconnect attempt.
    Down {
        retry_at_s: f64,
        backoff_s: f64,
        attempts: u32,
    },
    /// A reconnect was requested or the port opened; no valid frame yet.
    Connecting {
        since_s: f64,
        backoff_s: f64,
        attempts: u32,
    },
    Up {
        last_frame_s: f64,
    },
}

/// MCU faults that disarm: the motors or the sensors cannot be trusted, or the MCU rebooted or
/// disarmed itself.
pub const DISARMING_MCU_FAULTS: McuFaults = McuFaults(
    McuFaults::IMU.0
        | McuFaults::ENCODER.0
        | McuFaults::MOTOR_DRIVER.0
        | McuFaults::UNDERVOLTAGE.0
        | McuFaults::HOST_TIMEOUT.0,
);

#[derive(Clone, Debug)]
pub struct SafetySupervisor {
    config: SafetyConfig,
    now_s: f64,
    link: LinkState,
    armed_since_s: Option<f64>,
    estimator_ready: bool,
    last_tilt: Option<(f64, f64)>,
    last_command: Option<(f64, WheelVoltages)>,
    command_timed_out: bool,
    limiting: bool,
    mcu_faults: McuFaults,
}

impl SafetySupervisor {
    pub fn new(config: SafetyConfig) -> Result<SafetySupervisor, ParamError> {
        config.validate()?;
        Ok(SafetySupervisor {
            config,
            now_s: f64::NEG_INFINITY,
            link: LinkState::Down {
                retry_at_s: f64::NEG_INFINITY,
                backoff_s: config.reconnect_initial_backoff_s,
                attempts: 0,
            },
            armed_since_s: None,
            estimator_ready: false,
            last_tilt: None,
            last_command: None,
            command_timed_out: false,
            limiting: false,
            mcu_faults: McuFaults::NONE,
        })
    }

    pub fn is_armed(&self) -> bool {
        self.armed_since_s.is_some()
    }

    pub fn link(&self) -> LinkState {
        self.link
    }

    pub fn handle(&mut self, time_s: f64, input: SafetyInput) -> SafetyOutput {
        // time never runs backwards here: a stale or NaN stamp counts as "now"
        if time_s > self.now_s || self.now_s == f64::NEG_INFINITY && time_s.is_finite() {
            self.now_s = time_s;
        }
        let mut out = SafetyOutput::default();
        self.apply(input, &mut out);
        self.check_timeouts(&mut out);
        out.command = self.output_command(&mut out);
        out.armed = self.is_armed();
        out
    }

    fn fault(&self, out: &mut SafetyOutput, fault: Fault) {
        out.faults.push(FaultEvent {
            time_s: self.now_s,
            fault,
        });
    }

    fn disarm(&mut self, out: &mut SafetyOutput, reason: DisarmReason) {
        if self.armed_since_s.take().is_some() {
            out.actions.push(Action::SendDisarm(reason));
        }
    }

    fn apply(&mut self, input: SafetyInput, out: &mut SafetyOutput) {
        let now = self.now_s;
        match input {
            SafetyInput::Tick => {}
            SafetyInput::LinkOpened => {
                let (backoff_s, attempts) = self.backoff();
                self.link = LinkState::Connecting {
                    since_s: now,
                    backoff_s,
                    attempts,
                };
            }
            SafetyInput::LinkClosed => {
                self.fault(out, Fault::LinkClosed);
                self.link_down(out);
            }
            SafetyInput::FrameReceived => {
                self.link = LinkState::Up { last_frame_s: now };
            }
            SafetyInput::BadFrame(kind) => self.fault(out, Fault::BadFrame(kind)),
            SafetyInput::EstimatorReady(ready) => {
                self.estimator_ready = ready;
                if !ready {
                    self.last_tilt = None;
                    self.disarm(out, DisarmReason::Fault);
                }
            }
            SafetyInput::TiltEstimate { tilt_rad } => {
                self.last_tilt = Some((now, tilt_rad));
                if !within(tilt_rad.abs(), self.config.cutoff_tilt_rad) && self.is_armed() {
                    self.fault(out, Fault::TiltCutoff { tilt_rad });
                    self.disarm(out, DisarmReason::TiltCutoff);
                }
            }
            SafetyInput::Command { left_v, right_v } => {
                self.last_command = Some((now, WheelVoltages { left_v, right_v }));
                self.command_timed_out = false;
            }
            SafetyInput::McuStatus { armed, faults } => {
                let raised = faults.without(self.mcu_faults);
                self.mcu_faults = faults;
                if !raised.is_empty() {
                    self.fault(out, Fault::McuFault(raised));
                }
                if self.is_armed() && faults.0 & DISARMING_MCU_FAULTS.0 != 0 {
                    self.disarm(out, DisarmReason::Fault);
                }
                if let Some(since) = self.armed_since_s
                    && !armed
                    && now - since > self.config.mcu_arm_grace_s
                {
                    self.fault(out, Fault::McuDisarmed);
                    self.disarm(out, DisarmReason::Fault);
                }
            }
            SafetyInput::ArmRequest => match self.arm_refusal() {
                None => {
                    if self.armed_since_s.is_none() {
                        self.armed_since_s = Some(now);
                        // a command from before the arm must not drive the motors
                        self.last_command = None;
                        self.limiting = false;
                    }
                    out.actions.push(Action::SendArm);
                }
                Some(refusal) => self.fault(out, Fault::ArmRefused(refusal)),
            },
            SafetyInput::DisarmRequest => {
                self.disarm(out, DisarmReason::Operator);
                // the operator's disarm is always sent, even if the bridge thought it disarmed
                if !out
                    .actions
                    .contains(&Action::SendDisarm(DisarmReason::Operator))
                {
                    out.actions.push(Action::SendDisarm(DisarmReason::Operator));
                }
            }
        }
    }

    fn arm_refusal(&self) -> Option<ArmRefusal> {
        if !matches!(self.link, LinkState::Up { .. }) {
            return Some(ArmRefusal::LinkDown);
        }
        if !self.estimator_ready {
            return Some(ArmRefusal::NotCalibrated);
        }
        let blocking = McuFaults(self.mcu_faults.0 & DISARMING_MCU_FAULTS.0);
        if !blocking.is_empty() {
            return Some(ArmRefusal::McuFault(blocking));
        }
        match self.last_tilt {
            Some((t, _)) if self.now_s - t > self.config.estimate_timeout_s => {
                Some(ArmRefusal::NoTiltEstimate)
            }
            None => Some(ArmRefusal::NoTiltEstimate),
            Some((_, tilt_rad)) if !within(tilt_rad.abs(), self.config.arm_max_tilt_rad) => {
                Some(ArmRefusal::NotUpright { tilt_rad })
            }
            Some(_) => None,
        }
    }

    fn backoff(&self) -> (f64, u32) {
        match self.link {
            LinkState::Down {
                backoff_s,
                attempts,
                ..
            }
            | LinkState::Connecting {
                backoff_s,
                attempts,
                ..
            } => (backoff_s, attempts),
            LinkState::Up { .. } => (self.config.reconnect_initial_backoff_s, 0),
        }
    }

    /// Disarms and schedules the next reconnect: the first after the initial backoff, each
    /// failed one doubling it up to the maximum.
    fn link_down(&mut self, out: &mut SafetyOutput) {
        self.disarm(out, DisarmReason::LinkLost);
        let (backoff_s, attempts) = match self.link {
            LinkState::Up { .. } => (self.config.reconnect_initial_backoff_s, 0),
            _ => {
                let (b, a) = self.backoff();
                ((b * 2.0).min(self.config.reconnect_max_backoff_s), a)
            }
        };
        self.link = LinkState::Down {
            retry_at_s: self.now_s + backoff_s,
            backoff_s,
            attempts,
        };
    }

    fn check_timeouts(&mut self, out: &mut SafetyOutput) {
        let now = self.now_s;
        match self.link {
            LinkState::Up { last_frame_s } if now - last_frame_s > self.config.link_timeout_s => {
                self.fault(out, Fault::LinkTimeout);
                self.link_down(out);
            }
            LinkState::Connecting { since_s, .. } if now - since_s > self.config.link_timeout_s => {
                self.fault(out, Fault::LinkTimeout);
                self.link_down(out);
            }
            LinkState::Down {
                retry_at_s,
                backoff_s,
                attempts,
            } if now >= retry_at_s => {
                let attempt = attempts + 1;
                out.actions.push(Action::Reconnect { attempt });
                self.link = LinkState::Connecting {
                    since_s: now,
                    backoff_s,
                    attempts: attempt,
                };
            }
            _ => {}
        }
        if self.is_armed() {
            let stale = match self.last_tilt {
                Some((t, _)) => now - t > self.config.estimate_timeout_s,
                None => true,
            };
            if stale {
                self.fault(out, Fault::EstimateStale);
                self.disarm(out, DisarmReason::Fault);
            }
        }
    }

    fn output_command(&mut self, out: &mut SafetyOutput) -> WheelVoltages {
        if self.armed_since_s.is_none() {
            return WheelVoltages::default();
        }
        let Some((stamp, command)) = self.last_command else {
            return WheelVoltages::default();
        };
        if self.now_s - stamp > self.config.command_timeout_s {
            if !self.command_timed_out {
                self.command_timed_out = true;
                self.fault(out, Fault::CommandTimeout);
            }
            return WheelVoltages::default();
        }
        if !(command.left_v.is_finite() && command.right_v.is_finite()) {
            self.fault(out, Fault::NonFiniteCommand);
            self.last_command = None;
            return WheelVoltages::default();
        }
        let limit = self.config.voltage_limit_v;
        let over = command.left_v.abs().max(command.right_v.abs());
        if over > limit {
            if !self.limiting {
                self.limiting = true;
                let requested_v = if command.left_v.abs() >= command.right_v.abs() {
                    command.left_v
                } else {
                    command.right_v
                };
                self.fault(out, Fault::VoltageLimited { requested_v });
            }
        } else {
            self.limiting = false;
        }
        WheelVoltages {
            left_v: command.left_v.clamp(-limit, limit),
            right_v: command.right_v.clamp(-limit, limit),
        }
    }
}

/// `value ≤ limit`, false for NaN (so a NaN tilt is always beyond a limit).
fn within(value: f64, limit: f64) -> bool {
    value <= limit
}
