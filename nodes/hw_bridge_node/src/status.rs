//! Safety fault events as `hw_bridge/status` bits, log levels and one-line texts.

use balancebot_msgs::BridgeStatus;
use hw_bridge::protocol::McuFaults;
use hw_bridge::safety::{ArmRefusal, Fault, LinkState};
use rosnode::LogLevel;

/// The `BridgeStatus::FAULT_*` bit of `fault`.
pub fn fault_bit(fault: &Fault) -> u32 {
    match fault {
        Fault::ArmRefused(_) => BridgeStatus::FAULT_ARM_REFUSED,
        Fault::TiltCutoff { .. } => BridgeStatus::FAULT_TILT_CUTOFF,
        Fault::CommandTimeout => BridgeStatus::FAULT_COMMAND_TIMEOUT,
        Fault::NonFiniteCommand => BridgeStatus::FAULT_NON_FINITE_COMMAND,
        Fault::VoltageLimited { .. } => BridgeStatus::FAULT_VOLTAGE_LIMITED,
        Fault::LinkTimeout => BridgeStatus::FAULT_LINK_TIMEOUT,
        Fault::LinkClosed => BridgeStatus::FAULT_LINK_CLOSED,
        Fault::EstimateStale => BridgeStatus::FAULT_ESTIMATE_STALE,
        Fault::BadFrame(_) => BridgeStatus::FAULT_BAD_FRAME,
        Fault::McuFault(_) => BridgeStatus::FAULT_MCU_FAULT,
        Fault::McuDisarmed => BridgeStatus::FAULT_MCU_DISARMED,
    }
}

/// How loud a fault is in `/rosout`: the ones that stop the motors are errors.
pub fn fault_level(fault: &Fault) -> LogLevel {
    match fault {
        Fault::TiltCutoff { .. }
        | Fault::LinkTimeout
        | Fault::LinkClosed
        | Fault::EstimateStale
        | Fault::McuDisarmed => LogLevel::Error,
        Fault::McuFault(bits) if bits.0 & hw_bridge::safety::DISARMING_MCU_FAULTS.0 != 0 => {
            LogLevel::Error
        }
        _ => LogLevel::Warn,
    }
}

/// Names of the MCU fault bits set in `faults` (docs/protocol.md, section 7).
pub fn mcu_fault_names(faults: McuFaults) -> String {
    const NAMES: [&str; 9] = [
        "IMU",
        "ENCODER",
        "MOTOR_DRIVER",
        "UNDERVOLTAGE",
        "COMMAND_TIMEOUT",
        "HOST_TIMEOUT",
        "RX_FRAME_ERROR",
        "TX_OVERRUN",
        "RESET",
    ];
    let mut names: Vec<String> = (0..32)
        .filter(|bit| faults.0 & (1 << bit) != 0)
        .map(|bit| {
            NAMES
                .get(bit)
                .map(|n| n.to_string())
                .unwrap_or_else(|| format!("bit{bit}"))
        })
        .collect();
    if names.is_empty() {
        names.push("none".into());
    }
    names.join("|")
}

/// One line describing `fault`.
pub fn describe(fault: &Fault, limits: (f64, f64, f64)) -> String {
    let (cutoff_tilt_rad, command_timeout_s, link_timeout_s) = limits;
    match fault {
        Fault::ArmRefused(why) => format!(
            "arm refused: {}",
            match why {
                ArmRefusal::LinkDown => "the serial link is not up".to_string(),
                ArmRefusal::NotCalibrated => "the gyro is still calibrating".to_string(),
                ArmRefusal::NoTiltEstimate => "no recent tilt estimate".to_string(),
                ArmRefusal::NotUpright { tilt_rad } =>
                    format!("tilt {tilt_rad:.3} rad is not near upright"),
                ArmRefusal::McuFault(bits) => format!("the MCU reports {}", mcu_fault_names(*bits)),
            }
        ),
        Fault::TiltCutoff { tilt_rad } => {
            format!("tilt cutoff: |θ| = {tilt_rad:.3} rad > {cutoff_tilt_rad} rad, disarmed")
        }
        Fault::CommandTimeout => format!(
            "command watchdog: no voltage_command for {:.0} ms, motors at 0 V",
            command_timeout_s * 1e3
        ),
        Fault::NonFiniteCommand => "non-finite voltage command dropped, motors at 0 V".into(),
        Fault::VoltageLimited { requested_v } => {
            format!("voltage limited: {requested_v:.3} V requested")
        }
        Fault::LinkTimeout => format!(
            "link watchdog: no valid frame for {:.0} ms, disarmed, reconnecting",
            link_timeout_s * 1e3
        ),
        Fault::LinkClosed => "serial link closed, disarmed, reconnecting".into(),
        Fault::EstimateStale => "tilt estimate stale, disarmed".into(),
        Fault::BadFrame(kind) => format!("bad frame dropped ({kind:?})"),
        Fault::McuFault(bits) => format!("MCU fault raised: {}", mcu_fault_names(*bits)),
        Fault::McuDisarmed => "the MCU reports disarmed while armed: disarmed".into(),
    }
}

/// `up` | `connecting` | `down`.
pub fn link_name(link: LinkState) -> &'static str {
    match link {
        LinkState::Up { .. } => "up",
        LinkState::Connecting { .. } => "connecting",
        LinkState::Down { .. } => "down",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hw_bridge::protocol::FrameErrorKind;

    #[test]
    fn every_fault_has_its_own_bit() {
        let faults = [
            Fault::ArmRefused(ArmRefusal::LinkDown),
            Fault::TiltCutoff { tilt_rad: 0.7 },
            Fault::CommandTimeout,
            Fault::NonFiniteCommand,
            Fault::VoltageLimited { requested_v: 20.0 },
            Fault::LinkTimeout,
            Fault::LinkClosed,
            Fault::EstimateStale,
            Fault::BadFrame(FrameErrorKind::BadCrc),
            Fault::McuFault(McuFaults::IMU),
            Fault::McuDisarmed,
        ];
        let bits: Vec<u32> = faults.iter().map(fault_bit).collect();
        let union = bits.iter().fold(0, |a, b| a | b);
        assert_eq!(union.count_ones() as usize, faults.len());
        for fault in &faults {
            let text = describe(fault, (0.6, 0.05, 0.1));
            assert!(!text.is_empty() && !text.contains('\n'), "{text}");
        }
        assert_eq!(
            mcu_fault_names(McuFaults(McuFaults::RESET.0 | 1 << 12)),
            "RESET|bit12"
        );
    }
}
