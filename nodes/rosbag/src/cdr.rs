//! Plain CDR (XCDR1) driven by a parsed [`Schema`]: a generic [`Value`] tree, a fast
//! single-field [`FieldExtractor`], and a small [`CdrWriter`] for encoding.
//!
//! Layout: a 4-byte encapsulation header (`00 00` big-endian or `00 01` little-endian, then two
//! option bytes), then the fields in order, each primitive aligned to its size (8 for 64-bit
//! types) relative to the end of the header. Strings are a `u32` length counting the NUL, the
//! bytes and the NUL; sequences a `u32` count then the elements; fixed arrays just the elements.
//! A type without fields carries one `uint8` placeholder, as rosidl generates.
//!
//! Messages come from outside: every count of elements (a sequence's, a string's, a fixed
//! array's from the schema) is checked against the bytes left, at the fewest bytes an element
//! can take ([`Schema::min_wire_size`], at least 1), before anything is allocated or looped
//! over. So [`decode`] allocates in proportion to the message (a [`Value`] per element read)
//! and [`FieldExtractor::extract`] allocates nothing, whatever the message's counts claim.

use crate::msgdef::{Arity, BaseType, Field, Primitive, Schema};
use std::fmt;

/// Why a message could not be decoded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CdrError {
    /// The message ended inside a field.
    Truncated { offset: usize, needed: usize },
    /// The encapsulation header is not plain CDR.
    UnsupportedEncapsulation([u8; 2]),
    /// A string is not UTF-8 or lacks its NUL.
    BadString { offset: usize },
    /// A path names no field, or a field that is not a number.
    BadPath(String),
}

impl fmt::Display for CdrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Truncated { offset, needed } => {
                write!(
                    f,
                    "message truncated: {needed} bytes needed at offset {offset}"
                )
            }
            Self::UnsupportedEncapsulation(kind) => write!(
                f,
                "unsupported CDR encapsulation {:02x} {:02x} (only plain XCDR1 is read)",
                kind[0], kind[1]
            ),
            Self::BadString { offset } => write!(f, "malformed string at offset {offset}"),
            // names from the schema, which comes from the bag
            Self::BadPath(message) => f.write_str(&message.replace(['\n', '\r'], " ")),
        }
    }
}

impl std::error::Error for CdrError {}

/// A decoded value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Bool(bool),
    Int(i64),
    UInt(u64),
    Float(f64),
    String(String),
    Array(Vec<Value>),
    Struct(Vec<(String, Value)>),
}

impl Value {
    /// The field `name` of a struct.
    pub fn field(&self, name: &str) -> Option<&Value> {
        match self {
            Self::Struct(fields) => fields.iter().find(|(n, _)| n == name).map(|(_, v)| v),
            _ => None,
        }
    }

    /// Follows a dotted path (`header.stamp.sec`, `data[2]`).
    pub fn at(&self, path: &str) -> Option<&Value> {
        let mut value = self;
        for segment in path.split('.') {
            let (name, index) = split_index(segment).ok()?;
            value = value.field(name)?;
            if let Some(index) = index {
                match value {
                    Self::Array(items) => value = items.get(index)?,
                    _ => return None,
                }
            }
        }
        Some(value)
    }

    /// A number (or bool) as `f64`.
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Self::Bool(b) => Some(f64::from(u8::from(b))),
            Self::Int(i) => Some(i as f64),
            Self::UInt(u) => Some(u as f64),
            Self::Float(x) => Some(x),
            _ => None,
        }
    }
}

/// `name[3]` → (`name`, Some(3)).
fn split_index(segment: &str) -> Result<(&str, Option<usize>), CdrError> {
    match segment.split_once('[') {
        None => Ok((segment, None)),
        Some((name, rest)) => {
            let index = rest
                .strip_suffix(']')
                .and_then(|i| i.parse().ok())
                .ok_or_else(|| CdrError::BadPath(format!("bad index in `{segment}`")))?;
            Ok((name, Some(index)))
        }
    }
}

/// A read position in one CDR message.
struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
    little_endian: bool,
}

/// Where alignment counts from: just after the encapsulation header.
const HEADER_LEN: usize = 4;

impl<'a> Cursor<'a> {
    fn new(data: &'a [u8]) -> Result<Self, CdrError> {
        if data.len() < HEADER_LEN {
            return Err(CdrError::Truncated {
                offset: 0,
                needed: HEADER_LEN,
            });
        }
        let little_endian = match [data[0], data[1]] {
            [0, 0] => false,
            [0, 1] => true,
            kind => return Err(CdrError::UnsupportedEncapsulation(kind)),
        };
        Ok(Self {
            data,
            pos: HEADER_LEN,
            little_endian,
        })
    }

    #[inline]
    fn align(&mut self, alignment: usize) {
        let offset = self.pos - HEADER_LEN;
        self.pos += (alignment - offset % alignment) % alignment;
    }

    #[inline]
    fn take(&mut self, len: usize) -> Result<&'a [u8], CdrError> {
        let end = self.pos.checked_add(len).filter(|&e| e <= self.data.len());
        match end {
            Some(end) => {
                let bytes = &self.data[self.pos..end];
                self.pos = end;
                Ok(bytes)
            }
            None => Err(CdrError::Truncated {
                offset: self.pos,
                needed: len,
            }),
        }
    }

    #[inline]
    fn fixed<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        self.align(N);
        let bytes = self.take(N)?;
        let mut array = [0u8; N];
        array.copy_from_slice(bytes);
        if !self.little_endian {
            array.reverse();
        }
        Ok(array)
    }

    #[inline]
    fn u32(&mut self) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.fixed::<4>()?))
    }

    /// A count of elements, checked against the bytes left so a corrupt count cannot make us
    /// allocate or loop far beyond the message.
    fn count(&mut self, min_element_size: usize) -> Result<usize, CdrError> {
        let offset = self.pos;
        let count = self.u32()? as usize;
        self.check_fits(offset, count, min_element_size)?;
        Ok(count)
    }

    /// `count` elements of at least `min_element_size` bytes each must fit in what is left.
    fn check_fits(
        &self,
        offset: usize,
        count: usize,
        min_element_size: usize,
    ) -> Result<(), CdrError> {
        let needed = count.saturating_mul(min_element_size.max(1));
        if needed > self.data.len().saturating_sub(self.pos) {
            return Err(CdrError::Truncated { offset, needed });
        }
        Ok(())
    }

    fn primitive(&mut self, primitive: Primitive) -> Result<Value, CdrError> {
        Ok(match primitive {
            Primitive::Bool => Value::Bool(self.take(1)?[0] != 0),
            Primitive::Byte | Primitive::Char | Primitive::UInt8 => {
                Value::UInt(u64::from(self.take(1)?[0]))
            }
            Primitive::Int8 => Value::Int(i64::from(self.take(1)?[0] as i8)),
            Primitive::Int16 => Value::Int(i64::from(i16::from_le_bytes(self.fixed()?))),
            Primitive::UInt16 => Value::UInt(u64::from(u16::from_le_bytes(self.fixed()?))),
            Primitive::Int32 => Value::Int(i64::from(i32::from_le_bytes(self.fixed()?))),
            Primitive::UInt32 => Value::UInt(u64::from(u32::from_le_bytes(self.fixed()?))),
            Primitive::Int64 => Value::Int(i64::from_le_bytes(self.fixed()?)),
            Primitive::UInt64 => Value::UInt(u64::from_le_bytes(self.fixed()?)),
            Primitive::Float32 => Value::Float(f64::from(f32::from_le_bytes(self.fixed()?))),
            Primitive::Float64 => Value::Float(f64::from_le_bytes(self.fixed()?)),
            Primitive::String => Value::String(self.string()?),
            Primitive::WString => Value::String(self.wstring()?),
        })
    }

    fn number(&mut self, primitive: Primitive) -> Result<f64, CdrError> {
        Ok(match primitive {
            Primitive::Float64 => f64::from_le_bytes(self.fixed()?),
            Primitive::Float32 => f64::from(f32::from_le_bytes(self.fixed()?)),
            other => self
                .primitive(other)?
                .as_f64()
                .ok_or_else(|| CdrError::BadPath("not a number".into()))?,
        })
    }

    fn string(&mut self) -> Result<String, CdrError> {
        let offset = self.pos;
        let len = self.count(1)?;
        let bytes = self.take(len)?;
        // The length counts a terminating NUL; tolerate writers that omit it on empty strings.
        let text = match bytes.split_last() {
            Some((0, text)) => text,
            None => bytes,
            Some(_) => return Err(CdrError::BadString { offset }),
        };
        String::from_utf8(text.to_vec()).map_err(|_| CdrError::BadString { offset })
    }

    /// UTF-16 code units, counted without a terminator (Fast DDS's wstring layout).
    fn wstring(&mut self) -> Result<String, CdrError> {
        let offset = self.pos;
        let len = self.count(2)?;
        let mut units = Vec::with_capacity(len);
        for _ in 0..len {
            units.push(u16::from_le_bytes(self.fixed()?));
        }
        String::from_utf16(&units).map_err(|_| CdrError::BadString { offset })
    }

    fn skip_primitive(&mut self, primitive: Primitive, count: usize) -> Result<(), CdrError> {
        match primitive.size() {
            Some(size) if count > 0 => {
                self.align(size);
                self.take(size.saturating_mul(count)).map(|_| ())
            }
            Some(_) => Ok(()),
            None => {
                self.check_fits(self.pos, count, 4)?;
                for _ in 0..count {
                    let len = self.count(if primitive == Primitive::WString {
                        2
                    } else {
                        1
                    })?;
                    if primitive == Primitive::WString {
                        self.align(2);
                        self.take(len * 2)?;
                    } else {
                        self.take(len)?;
                    }
                }
                Ok(())
            }
        }
    }
}

/// How many elements `field` has here, checked against the bytes left (a fixed array's count
/// comes from the schema, which comes from the bag: it is checked like a sequence's).
fn element_count(cursor: &mut Cursor, schema: &Schema, field: &Field) -> Result<usize, CdrError> {
    let min_size = schema.min_element_size(&field.base);
    match field.arity {
        Arity::Single => Ok(1),
        Arity::Fixed(n) => {
            cursor.check_fits(cursor.pos, n, min_size)?;
            Ok(n)
        }
        Arity::Bounded(_) | Arity::Unbounded => cursor.count(min_size),
    }
}

/// Decodes a whole message of the schema's root type.
pub fn decode(schema: &Schema, data: &[u8]) -> Result<Value, CdrError> {
    let mut cursor = Cursor::new(data)?;
    decode_struct(schema, schema.root, &mut cursor)
}

fn decode_struct(schema: &Schema, index: usize, cursor: &mut Cursor) -> Result<Value, CdrError> {
    let message_type = &schema.types[index];
    if message_type.fields.is_empty() {
        cursor.take(1)?;
        return Ok(Value::Struct(Vec::new()));
    }
    let mut fields = Vec::with_capacity(message_type.fields.len());
    for field in &message_type.fields {
        let one = |cursor: &mut Cursor| match field.base {
            BaseType::Primitive(p) => cursor.primitive(p),
            BaseType::Nested(nested) => decode_struct(schema, nested, cursor),
        };
        let value = match field.arity {
            Arity::Single => one(cursor)?,
            _ => {
                let count = element_count(cursor, schema, field)?;
                let mut items = Vec::with_capacity(count);
                for _ in 0..count {
                    items.push(one(cursor)?);
                }
                Value::Array(items)
            }
        };
        fields.push((field.name.clone(), value));
    }
    Ok(Value::Struct(fields))
}

fn skip_struct(schema: &Schema, index: usize, cursor: &mut Cursor) -> Result<(), CdrError> {
    let message_type = &schema.types[index];
    if message_type.fields.is_empty() {
        return cursor.take(1).map(|_| ());
    }
    for field in &message_type.fields {
        skip_field(schema, field, cursor)?;
    }
    Ok(())
}

fn skip_field(schema: &Schema, field: &Field, cursor: &mut Cursor) -> Result<(), CdrError> {
    let count = element_count(cursor, schema, field)?;
    match field.base {
        BaseType::Primitive(p) => cursor.skip_primitive(p, count),
        BaseType::Nested(nested) => {
            for _ in 0..count {
                skip_struct(schema, nested, cursor)?;
            }
            Ok(())
        }
    }
}

/// One step of a compiled path: skip the fields before `field` of type `type_index`, then
/// enter it (and pick element `element` of an array field).
#[derive(Clone, Debug)]
struct Step {
    type_index: usize,
    field: usize,
    element: Option<usize>,
}

/// Reads one numeric field, by path, straight from CDR bytes without building a [`Value`]:
/// the fields before it are skipped, not decoded.
#[derive(Clone, Debug)]
pub struct FieldExtractor {
    schema: Schema,
    steps: Vec<Step>,
    leaf: Primitive,
}

impl FieldExtractor {
    /// Compiles `path` (`tilt`, `header.stamp.sec`, `orientation.w`, `data[2]`) for the schema's
    /// root type. The leaf must be a number or bool.
    pub fn new(schema: &Schema, path: &str) -> Result<Self, CdrError> {
        let mut steps = Vec::new();
        let mut type_index = schema.root;
        let mut leaf = None;
        let segments: Vec<&str> = path.split('.').collect();
        for (position, segment) in segments.iter().enumerate() {
            let (name, element) = split_index(segment)?;
            let message_type = &schema.types[type_index];
            let field_index = message_type
                .fields
                .iter()
                .position(|f| f.name == name)
                .ok_or_else(|| {
                    let names: Vec<&str> = message_type
                        .fields
                        .iter()
                        .map(|f| f.name.as_str())
                        .collect();
                    CdrError::BadPath(format!(
                        "{} has no field `{name}` (fields: {})",
                        message_type.name,
                        names.join(", ")
                    ))
                })?;
            let field = &message_type.fields[field_index];
            match (field.arity, element) {
                (Arity::Single, Some(_)) => {
                    return Err(CdrError::BadPath(format!("`{name}` is not an array")));
                }
                (Arity::Fixed(n), Some(i)) if i >= n => {
                    return Err(CdrError::BadPath(format!("`{name}` has only {n} elements")));
                }
                (Arity::Single, None) => {}
                (_, None) => {
                    return Err(CdrError::BadPath(format!(
                        "`{name}` is an array: give an element, e.g. `{name}[0]`"
                    )));
                }
                _ => {}
            }
            steps.push(Step {
                type_index,
                field: field_index,
                element,
            });
            let last = position + 1 == segments.len();
            match (&field.base, last) {
                (BaseType::Nested(nested), false) => type_index = *nested,
                (BaseType::Primitive(p), true) if p.is_numeric() => leaf = Some(*p),
                (BaseType::Primitive(_), true) => {
                    return Err(CdrError::BadPath(format!("`{path}` is not a number")));
                }
                (BaseType::Primitive(_), false) => {
                    return Err(CdrError::BadPath(format!("`{name}` has no fields")));
                }
                (BaseType::Nested(_), true) => {
                    return Err(CdrError::BadPath(format!(
                        "`{path}` is a message, not a number"
                    )));
                }
            }
        }
        let leaf = leaf.ok_or_else(|| CdrError::BadPath("empty field path".into()))?;
        Ok(Self {
            schema: schema.clone(),
            steps,
            leaf,
        })
    }

    /// The field's value in one message.
    pub fn extract(&self, data: &[u8]) -> Result<f64, CdrError> {
        let mut cursor = Cursor::new(data)?;
        let schema = &self.schema;
        for step in &self.steps {
            let fields = &schema.types[step.type_index].fields;
            for field in &fields[..step.field] {
                skip_field(schema, field, &mut cursor)?;
            }
            let field = &fields[step.field];
            if let Some(element) = step.element {
                let count = element_count(&mut cursor, schema, field)?;
                if element >= count {
                    return Err(CdrError::BadPath(format!(
                        "`{}` has {count} elements, not {}",
                        field.name,
                        element + 1
                    )));
                }
                match field.base {
                    BaseType::Primitive(p) => cursor.skip_primitive(p, element)?,
                    BaseType::Nested(nested) => {
                        for _ in 0..element {
                            skip_struct(schema, nested, &mut cursor)?;
                        }
                    }
                }
            }
        }
        cursor.number(self.leaf)
    }
}

/// Appends XCDR1 little-endian fields with the alignment rules above.
#[derive(Clone, Debug)]
pub struct CdrWriter {
    buffer: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// Starts a message: the little-endian encapsulation header.
    pub fn new() -> Self {
        let mut buffer = Vec::with_capacity(64);
        buffer.extend_from_slice(&[0, 1, 0, 0]);
        Self { buffer }
    }

    fn align(&mut self, alignment: usize) {
        let offset = self.buffer.len() - HEADER_LEN;
        let padding = (alignment - offset % alignment) % alignment;
        self.buffer.resize(self.buffer.len() + padding, 0);
    }

    pub fn bool(&mut self, value: bool) -> &mut Self {
        self.buffer.push(u8::from(value));
        self
    }
    pub fn u8(&mut self, value: u8) -> &mut Self {
        self.buffer.push(value);
        self
    }
    pub fn i8(&mut self, value: i8) -> &mut Self {
        self.buffer.push(value as u8);
        self
    }
    pub fn i16(&mut self, value: i16) -> &mut Self {
        self.align(2);
        self.buffer.extend_from_slice(&value.to_le_bytes());
        self
    }
    pub fn u16(&mut self, value: u16) -> &mut Self {
        self.align(2);
        self.buffer.extend_from_slice(&value.to_le_bytes());
        self
    }
    pub fn i32(&mut self, value: i32) -> &mut Self {
        self.align(4);
        self.buffer.extend_from_slice(&value.to_le_bytes());
        self
    }
    pub fn u32(&mut self, value: u32) -> &mut Self {
        self.align(4);
        self.buffer.extend_from_slice(&value.to_le_bytes());
        self
    }
    pub fn i64(&mut self, value: i64) -> &mut Self {
        self.align(8);
        self.buffer.extend_from_slice(&value.to_le_bytes());
        self
    }
    pub fn u64(&mut self, value: u64) -> &mut Self {
        self.align(8);
        self.buffer.extend_from_slice(&value.to_le_bytes());
        self
    }
    pub fn f32(&mut self, value: f32) -> &mut Self {
        self.align(4);
        self.buffer.extend_from_slice(&value.to_le_bytes());
        self
    }
    pub fn f64(&mut self, value: f64) -> &mut Self {
        self.align(8);
        self.buffer.extend_from_slice(&value.to_le_bytes());
        self
    }
    pub fn string(&mut self, value: &str) -> &mut Self {
        self.u32(value.len() as u32 + 1);
        self.buffer.extend_from_slice(value.as_bytes());
        self.buffer.push(0);
        self
    }
    /// A sequence's element count (write the elements after it).
    pub fn sequence_len(&mut self, len: usize) -> &mut Self {
        self.u32(len as u32)
    }
    /// `builtin_interfaces/Time` from nanoseconds.
    pub fn time(&mut self, nanoseconds: i64) -> &mut Self {
        let sec = nanoseconds.div_euclid(1_000_000_000);
        let nanosec = nanoseconds.rem_euclid(1_000_000_000);
        self.i32(sec as i32).u32(nanosec as u32)
    }

    pub fn into_bytes(self) -> Vec<u8> {
        self.buffer
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STATE: &str = "std_msgs/Header header\nfloat64 position\nfloat64 velocity\nfloat64 tilt\nfloat64 tilt_rate\n\
================================================================================\n\
MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
================================================================================\n\
MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

    fn state_message(frame: &str) -> Vec<u8> {
        let mut writer = CdrWriter::new();
        writer
            .time(1_500_000_000)
            .string(frame)
            .f64(1.0)
            .f64(2.0)
            .f64(3.0)
            .f64(4.0);
        writer.into_bytes()
    }

    #[test]
    fn decode_and_extract_agree() {
        let schema = Schema::parse("balancebot_msgs/msg/StateEstimate", STATE).unwrap();
        for frame in ["", "b", "base_link"] {
            let data = state_message(frame);
            let value = decode(&schema, &data).unwrap();
            assert_eq!(value.at("tilt").unwrap().as_f64(), Some(3.0));
            assert_eq!(
                value.at("header.frame_id"),
                Some(&Value::String(frame.into()))
            );
            let tilt = FieldExtractor::new(&schema, "tilt").unwrap();
            assert_eq!(tilt.extract(&data).unwrap(), 3.0);
            let nanosec = FieldExtractor::new(&schema, "header.stamp.nanosec").unwrap();
            assert_eq!(nanosec.extract(&data).unwrap(), 5e8);
        }
    }

    #[test]
    fn truncated_messages_are_errors() {
        let schema = Schema::parse("balancebot_msgs/msg/StateEstimate", STATE).unwrap();
        let data = state_message("frame");
        let tilt = FieldExtractor::new(&schema, "tilt").unwrap();
        for len in 0..data.len() {
            assert!(decode(&schema, &data[..len]).is_err());
            if len < data.len() - 8 {
                assert!(tilt.extract(&data[..len]).is_err());
            }
        }
    }

    #[test]
    fn bad_paths_name_the_fields() {
        let schema = Schema::parse("balancebot_msgs/msg/StateEstimate", STATE).unwrap();
        let error = FieldExtractor::new(&schema, "theta").unwrap_err();
        assert!(error.to_string().contains("tilt_rate"), "{error}");
        assert!(FieldExtractor::new(&schema, "header").is_err());
        assert!(FieldExtractor::new(&schema, "header.frame_id").is_err());
    }

    #[test]
    fn big_endian_is_read() {
        let schema = Schema::parse("a/msg/B", "int16 a\nfloat64 b\n").unwrap();
        let mut data = vec![0, 0, 0, 0, 0x01, 0x02, 0, 0, 0, 0, 0, 0];
        data.extend_from_slice(&2.5f64.to_be_bytes());
        let value = decode(&schema, &data).unwrap();
        assert_eq!(value.at("a"), Some(&Value::Int(0x0102)));
        assert_eq!(value.at("b"), Some(&Value::Float(2.5)));
    }
}
