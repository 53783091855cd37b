//! Whole serialized samples as ROS 2 stores them (rosbag2 `cdr`): XCDR1 little-endian with its
//! 4-byte encapsulation header.

use byteorder::{BigEndian, LittleEndian};
use serde::{Serialize, de::DeserializeOwned};
use std::fmt;

/// The encapsulation header of plain CDR, little-endian (`CDR_LE`).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// The encapsulation header of plain CDR, big-endian (`CDR_BE`).
pub const CDR_BE_HEADER: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// A sample that could not be encoded or decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct CdrError(String);

impl fmt::Display for CdrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "CDR: {}", self.0)
    }
}

impl std::error::Error for CdrError {}

/// The CDR body of `value` (no encapsulation header), little-endian.
pub fn encode_body<T: Serialize>(value: &T) -> Result<Vec<u8>, CdrError> {
    cdr_encoding::to_vec::<T, LittleEndian>(value).map_err(|e| CdrError(e.to_string()))
}

/// A complete sample: the `CDR_LE` header, then the body.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, CdrError> {
    let mut sample = CDR_LE_HEADER.to_vec();
    sample.extend(encode_body(value)?);
    Ok(sample)
}

/// Decodes a complete sample (either byte order); trailing padding is allowed.
pub fn decode<T: DeserializeOwned>(sample: &[u8]) -> Result<T, CdrError> {
    let (header, body) = sample
        .split_at_checked(4)
        .ok_or_else(|| CdrError(format!("sample of {} bytes has no header", sample.len())))?;
    let result = match header[..2] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<T, BigEndian>(body),
        _ => {
            return Err(CdrError(format!(
                "encapsulation {:02x}{:02x} is not plain CDR (XCDR2 is not supported)",
                header[0], header[1]
            )));
        }
    };
    result
        .map(|(value, _consumed)| value)
        .map_err(|e| CdrError(e.to_string()))
}
