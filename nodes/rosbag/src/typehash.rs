//! RIHS01 type hashes (REP 2011): SHA-256 of the type description as canonical JSON.
//!
//! The hashed JSON holds the type's name and fields (name, type id, capacity, string capacity,
//! nested type name; no default values, no constants) and every referenced type, sorted by
//! name, serialised with Python `json.dumps`' default separators.

use crate::msgdef::{Arity, BaseType, Primitive, Schema};
use sha2::{Digest, Sha256};
use std::collections::BTreeSet;
use std::fmt::Write as _;

/// type_description_interfaces/msg/FieldType ids.
fn base_type_id(primitive: Primitive, string_bound: Option<usize>) -> u8 {
    match primitive {
        Primitive::Int8 => 2,
        // rosidl maps the .msg `char` to uint8.
        Primitive::UInt8 | Primitive::Char => 3,
        Primitive::Int16 => 4,
        Primitive::UInt16 => 5,
        Primitive::Int32 => 6,
        Primitive::UInt32 => 7,
        Primitive::Int64 => 8,
        Primitive::UInt64 => 9,
        Primitive::Float32 => 10,
        Primitive::Float64 => 11,
        Primitive::Bool => 15,
        Primitive::Byte => 16,
        Primitive::String if string_bound.is_some() => 21,
        Primitive::String => 17,
        Primitive::WString if string_bound.is_some() => 22,
        Primitive::WString => 18,
    }
}

const NESTED_TYPE_ID: u8 = 1;
const FIXED_ARRAY_OFFSET: u8 = 48;
const BOUNDED_SEQUENCE_OFFSET: u8 = 96;
const UNBOUNDED_SEQUENCE_OFFSET: u8 = 144;

fn json_string(text: &str) -> String {
    let mut quoted = String::with_capacity(text.len() + 2);
    quoted.push('"');
    for c in text.chars() {
        match c {
            '"' => quoted.push_str("\\\""),
            '\\' => quoted.push_str("\\\\"),
            c if (c as u32) < 0x20 || !c.is_ascii() => {
                let mut units = [0u16; 2];
                for unit in c.encode_utf16(&mut units) {
                    let _ = write!(quoted, "\\u{unit:04x}");
                }
            }
            c => quoted.push(c),
        }
    }
    quoted.push('"');
    quoted
}

fn type_description_json(schema: &Schema, index: usize) -> String {
    let message_type = &schema.types[index];
    let mut fields = Vec::new();
    if message_type.fields.is_empty() {
        // rosidl gives a type without fields this placeholder member.
        fields.push(
            "{\"name\": \"structure_needs_at_least_one_member\", \"type\": {\"type_id\": 3, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"\"}}"
                .to_string(),
        );
    }
    for field in &message_type.fields {
        let (base_id, nested_name) = match &field.base {
            BaseType::Primitive(p) => (base_type_id(*p, field.string_bound), String::new()),
            BaseType::Nested(nested) => (NESTED_TYPE_ID, schema.types[*nested].name.clone()),
        };
        let (type_id, capacity) = match field.arity {
            Arity::Single => (base_id, 0),
            Arity::Fixed(n) => (base_id + FIXED_ARRAY_OFFSET, n),
            Arity::Bounded(n) => (base_id + BOUNDED_SEQUENCE_OFFSET, n),
            Arity::Unbounded => (base_id + UNBOUNDED_SEQUENCE_OFFSET, 0),
        };
        fields.push(format!(
            "{{\"name\": {}, \"type\": {{\"type_id\": {type_id}, \"capacity\": {capacity}, \"string_capacity\": {}, \"nested_type_name\": {}}}}}",
            json_string(&field.name),
            field.string_bound.unwrap_or(0),
            json_string(&nested_name)
        ));
    }
    format!(
        "{{\"type_name\": {}, \"fields\": [{}]}}",
        json_string(&message_type.name),
        fields.join(", ")
    )
}

fn collect_references(schema: &Schema, index: usize, seen: &mut BTreeSet<(String, usize)>) {
    for field in &schema.types[index].fields {
        if let BaseType::Nested(nested) = field.base
            && seen.insert((schema.types[nested].name.clone(), nested))
        {
            collect_references(schema, nested, seen);
        }
    }
}

/// `RIHS01_<hex sha256>` of the schema's root type.
pub fn rihs01(schema: &Schema) -> String {
    let mut references = BTreeSet::new();
    collect_references(schema, schema.root, &mut references);
    let referenced: Vec<String> = references
        .iter()
        .map(|(_, index)| type_description_json(schema, *index))
        .collect();
    let json = format!(
        "{{\"type_description\": {}, \"referenced_type_descriptions\": [{}]}}",
        type_description_json(schema, schema.root),
        referenced.join(", ")
    );
    let digest = Sha256::digest(json.as_bytes());
    let mut text = String::from("RIHS01_");
    for byte in digest {
        let _ = write!(text, "{byte:02x}");
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float64_matches_the_reference_hash() {
        let schema = Schema::parse("std_msgs/msg/Float64", "float64 data\n").unwrap();
        assert_eq!(
            rihs01(&schema),
            "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a"
        );
    }

    #[test]
    fn imu_matches_the_reference_hash() {
        let text = "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n\
geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\n\
float64[9] linear_acceleration_covariance\n\
================================================================================\nMSG: geometry_msgs/Quaternion\n\
float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n\
================================================================================\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n\
================================================================================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
================================================================================\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
        let schema = Schema::parse("sensor_msgs/msg/Imu", text).unwrap();
        assert_eq!(
            rihs01(&schema),
            "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b"
        );
    }

    /// Reference values computed by the Python `rosbags` package (`hash_rihs01`). No `char`
    /// here: rosbags gives it type id 13, rosbag2 (and we) 3, as rosidl maps `char` to uint8 —
    /// the fixture test `type_hashes_match_rosbag2` checks that against hashes rosbag2 wrote.
    #[test]
    fn every_field_kind_and_empty_types_match_rosbags() {
        let mix = Schema::parse(
            "x_msgs/msg/Mix",
            "byte b\nstring<=5 s\nint32[3] a\nfloat64[<=4] q\nuint8[] u\nstring<=3[2] sa\nbool t\n",
        )
        .unwrap();
        assert_eq!(
            rihs01(&mix),
            "RIHS01_2bd795be9e65b65126d3585cc16da5fa45180ee56d888a5f7cb57816b6aae527"
        );
        let empty = Schema::parse("x_msgs/msg/Empty", "int32 FOO=1\n").unwrap();
        assert_eq!(
            rihs01(&empty),
            "RIHS01_d8ce6b6e3f96dafc7e4deac90ce1e7136b9d3ec2db5293131a4f073ff88a1a8d"
        );
    }
}
