//! `ros2msg` schema text (a root .msg definition followed by its dependencies) parsed into types.
//!
//! rosbag2 stores a schema as the root type's .msg text, then for each dependency a line of `=`
//! characters, a line `MSG: <pkg>/<Type>` and that type's .msg text. Names come in two styles
//! (`pkg/msg/Type` and the older `pkg/Type`); both are normalised to `pkg/msg/Type`. Constants
//! are parsed and kept apart from fields (they are not on the wire); default values are kept as
//! text.

use std::collections::HashMap;
use std::fmt;

/// A primitive ROS 2 type (strings included: they are leaves of the value tree).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Primitive {
    Bool,
    /// `byte` (IDL `octet`).
    Byte,
    /// `char`, which ROS 2 maps to `uint8`.
    Char,
    Int8,
    UInt8,
    Int16,
    UInt16,
    Int32,
    UInt32,
    Int64,
    UInt64,
    Float32,
    Float64,
    String,
    WString,
}

impl Primitive {
    fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "bool" => Self::Bool,
            "byte" => Self::Byte,
            "char" => Self::Char,
            "int8" => Self::Int8,
            "uint8" => Self::UInt8,
            "int16" => Self::Int16,
            "uint16" => Self::UInt16,
            "int32" => Self::Int32,
            "uint32" => Self::UInt32,
            "int64" => Self::Int64,
            "uint64" => Self::UInt64,
            "float32" => Self::Float32,
            "float64" => Self::Float64,
            "string" => Self::String,
            "wstring" => Self::WString,
            _ => return None,
        })
    }

    /// Size on the wire (and alignment, in XCDR1) of a fixed-size primitive; `None` for strings.
    pub fn size(self) -> Option<usize> {
        match self {
            Self::Bool | Self::Byte | Self::Char | Self::Int8 | Self::UInt8 => Some(1),
            Self::Int16 | Self::UInt16 => Some(2),
            Self::Int32 | Self::UInt32 | Self::Float32 => Some(4),
            Self::Int64 | Self::UInt64 | Self::Float64 => Some(8),
            Self::String | Self::WString => None,
        }
    }

    /// Whether the primitive is a number (or bool) that converts to `f64`.
    pub fn is_numeric(self) -> bool {
        self.size().is_some()
    }
}

/// What a field's elements are.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BaseType {
    Primitive(Primitive),
    /// Index of a message type in [`Schema::types`].
    Nested(usize),
}

/// Whether a field is a single value, a fixed array or a sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arity {
    Single,
    Fixed(usize),
    /// `T[<=N]`: on the wire exactly like an unbounded sequence.
    Bounded(usize),
    Unbounded,
}

/// One field of a message type.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    pub name: String,
    pub base: BaseType,
    /// `N` of `string<=N`; the wire format does not change.
    pub string_bound: Option<usize>,
    pub arity: Arity,
    /// The default value as written in the .msg text.
    pub default: Option<String>,
}

/// A constant (`TYPE NAME=VALUE`): part of the definition, not of the message on the wire.
#[derive(Clone, Debug, PartialEq)]
pub struct Constant {
    pub name: String,
    pub type_name: String,
    pub value: String,
}

/// One message type.
#[derive(Clone, Debug, PartialEq)]
pub struct MessageType {
    /// Normalised `pkg/msg/Type` (or `pkg/srv/Type_Event` etc. as given).
    pub name: String,
    pub fields: Vec<Field>,
    pub constants: Vec<Constant>,
}

/// A root type with every type it depends on, resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct Schema {
    pub types: Vec<MessageType>,
    /// Index of the root type in `types`.
    pub root: usize,
}

/// Why a schema text could not be parsed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SchemaError(pub String);

impl fmt::Display for SchemaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SchemaError {}

/// `pkg/Type` → `pkg/msg/Type`; names that already have a middle part are kept.
pub fn normalize_type_name(name: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [package, type_name] => format!("{package}/msg/{type_name}"),
        _ => name.to_string(),
    }
}

fn package_of(name: &str) -> &str {
    name.split('/').next().unwrap_or("")
}

fn short_name_of(name: &str) -> &str {
    name.rsplit('/').next().unwrap_or(name)
}

/// A field as written, its nested type not resolved yet.
struct RawField {
    type_name: Option<String>,
    primitive: Option<Primitive>,
    string_bound: Option<usize>,
    arity: Arity,
    name: String,
    default: Option<String>,
}

struct RawType {
    name: String,
    fields: Vec<RawField>,
    constants: Vec<Constant>,
}

impl Schema {
    /// Parses `text` as the `ros2msg` schema of type `root_name`.
    pub fn parse(root_name: &str, text: &str) -> Result<Schema, SchemaError> {
        let mut raw_types = Vec::new();
        let mut current_name = normalize_type_name(root_name);
        let mut current_lines: Vec<&str> = Vec::new();
        let mut sections: Vec<(String, Vec<&str>)> = Vec::new();
        for line in text.lines() {
            let trimmed = line.trim();
            if trimmed.len() >= 3 && trimmed.bytes().all(|b| b == b'=') {
                sections.push((current_name.clone(), std::mem::take(&mut current_lines)));
                current_name.clear();
                continue;
            }
            if current_name.is_empty() {
                if let Some(name) = trimmed.strip_prefix("MSG:") {
                    current_name = normalize_type_name(name.trim());
                    continue;
                }
                if trimmed.is_empty() {
                    continue;
                }
                return Err(SchemaError(format!(
                    "expected `MSG: <type>` after a separator line, found `{trimmed}`"
                )));
            }
            current_lines.push(line);
        }
        if !current_name.is_empty() {
            sections.push((current_name, current_lines));
        }
        for (name, lines) in sections {
            match lines.iter().position(|l| l.trim() == "---") {
                Some(split) if raw_types.is_empty() => {
                    raw_types.extend(service_event_types(
                        &name,
                        &lines[..split],
                        &lines[split + 1..],
                    )?);
                }
                _ => raw_types.push(parse_type(&name, &lines)?),
            }
        }
        resolve(raw_types)
    }

    pub fn root_type(&self) -> &MessageType {
        &self.types[self.root]
    }

    /// Index of a type by (normalised) name.
    pub fn find(&self, name: &str) -> Option<usize> {
        let name = normalize_type_name(name);
        self.types.iter().position(|t| t.name == name)
    }
}

/// rosbag2 stores the `.srv` text (request `---` response) as the schema of a service-event
/// topic; the message on the wire is the `<Service>_Event` type rosidl generates around it.
fn service_event_types(
    name: &str,
    request: &[&str],
    response: &[&str],
) -> Result<Vec<RawType>, SchemaError> {
    let base = name.strip_suffix("_Event").unwrap_or(name);
    let event_lines = [
        "service_msgs/msg/ServiceEventInfo info".to_string(),
        format!("{base}_Request[<=1] request"),
        format!("{base}_Response[<=1] response"),
    ];
    let event_lines: Vec<&str> = event_lines.iter().map(String::as_str).collect();
    Ok(vec![
        parse_type(name, &event_lines)?,
        parse_type(&format!("{base}_Request"), request)?,
        parse_type(&format!("{base}_Response"), response)?,
        parse_type(
            "service_msgs/msg/ServiceEventInfo",
            &[
                "uint8 event_type",
                "builtin_interfaces/msg/Time stamp",
                "char[16] client_gid",
                "int64 sequence_number",
            ],
        )?,
        parse_type(
            "builtin_interfaces/msg/Time",
            &["int32 sec", "uint32 nanosec"],
        )?,
    ])
}

/// Removes a `#` comment that is not inside a quoted string.
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), _) if c == q => quote = None,
            (None, '#') => return &line[..i],
            _ => {}
        }
    }
    line
}

fn parse_type(name: &str, lines: &[&str]) -> Result<RawType, SchemaError> {
    let mut fields = Vec::new();
    let mut constants = Vec::new();
    for line in lines {
        let content = strip_comment(line).trim();
        if content.is_empty() {
            continue;
        }
        let (type_token, rest) = content
            .split_once(char::is_whitespace)
            .ok_or_else(|| SchemaError(format!("{name}: `{content}` has a type but no name")))?;
        let rest = rest.trim_start();
        let name_end = rest
            .find(|c: char| c.is_whitespace() || c == '=')
            .unwrap_or(rest.len());
        let field_name = &rest[..name_end];
        let after_name = rest[name_end..].trim();
        if field_name.is_empty() {
            return Err(SchemaError(format!(
                "{name}: `{content}` has no field name"
            )));
        }
        if let Some(value) = after_name.strip_prefix('=') {
            // String constants keep their whole text, comments included, as rosidl does.
            let value = if type_token.starts_with("string") {
                line.split_once('=').map_or("", |(_, v)| v).trim()
            } else {
                value.trim()
            };
            constants.push(Constant {
                name: field_name.to_string(),
                type_name: type_token.to_string(),
                value: value.to_string(),
            });
            continue;
        }
        let (element, arity) = parse_arity(type_token)
            .ok_or_else(|| SchemaError(format!("{name}: bad array type `{type_token}`")))?;
        let (element, string_bound) = match element.split_once("<=") {
            Some((base, bound)) => {
                let bound = bound.parse().map_err(|_| {
                    SchemaError(format!("{name}: bad string bound in `{type_token}`"))
                })?;
                (base, Some(bound))
            }
            None => (element, None),
        };
        let primitive = Primitive::from_name(element);
        fields.push(RawField {
            type_name: primitive.is_none().then(|| element.to_string()),
            primitive,
            string_bound,
            arity,
            name: field_name.to_string(),
            default: (!after_name.is_empty()).then(|| after_name.to_string()),
        });
    }
    Ok(RawType {
        name: name.to_string(),
        fields,
        constants,
    })
}

/// Splits `T[3]`, `T[<=3]`, `T[]` into the element type and arity.
fn parse_arity(token: &str) -> Option<(&str, Arity)> {
    let Some(open) = token.find('[') else {
        return Some((token, Arity::Single));
    };
    let inside = token[open + 1..].strip_suffix(']')?;
    let arity = if inside.is_empty() {
        Arity::Unbounded
    } else if let Some(bound) = inside.strip_prefix("<=") {
        Arity::Bounded(bound.trim().parse().ok()?)
    } else {
        Arity::Fixed(inside.trim().parse().ok()?)
    };
    Some((&token[..open], arity))
}

fn resolve(raw_types: Vec<RawType>) -> Result<Schema, SchemaError> {
    let index_by_name: HashMap<String, usize> = raw_types
        .iter()
        .enumerate()
        .map(|(i, t)| (t.name.clone(), i))
        .collect();
    let lookup = |owner: &str, reference: &str| -> Option<usize> {
        if reference.contains('/') {
            return index_by_name.get(&normalize_type_name(reference)).copied();
        }
        // Unqualified: the owner's own package first, then `Header` as in ROS 1 files, then any
        // single type of that short name.
        let same_package = format!("{}/msg/{reference}", package_of(owner));
        if let Some(&i) = index_by_name.get(&same_package) {
            return Some(i);
        }
        if reference == "Header"
            && let Some(&i) = index_by_name.get("std_msgs/msg/Header")
        {
            return Some(i);
        }
        let mut candidates = raw_types
            .iter()
            .enumerate()
            .filter(|(_, t)| short_name_of(&t.name) == reference);
        match (candidates.next(), candidates.next()) {
            (Some((i, _)), None) => Some(i),
            _ => None,
        }
    };
    let mut types = Vec::with_capacity(raw_types.len());
    for raw in &raw_types {
        let mut fields = Vec::with_capacity(raw.fields.len());
        for field in &raw.fields {
            let base = match (field.primitive, &field.type_name) {
                (Some(p), _) => BaseType::Primitive(p),
                (None, Some(reference)) => {
                    BaseType::Nested(lookup(&raw.name, reference).ok_or_else(|| {
                        SchemaError(format!(
                            "{}: message definition not found for field `{}` of type `{reference}`",
                            raw.name, field.name
                        ))
                    })?)
                }
                (None, None) => unreachable!("a field is either primitive or named"),
            };
            fields.push(Field {
                name: field.name.clone(),
                base,
                string_bound: field.string_bound,
                arity: field.arity,
                default: field.default.clone(),
            });
        }
        types.push(MessageType {
            name: raw.name.clone(),
            fields,
            constants: raw.constants.clone(),
        });
    }
    check_acyclic(&types)?;
    Ok(Schema { types, root: 0 })
}

/// A type that contains itself would make decoding recurse forever.
fn check_acyclic(types: &[MessageType]) -> Result<(), SchemaError> {
    fn visit(types: &[MessageType], index: usize, state: &mut [u8]) -> Result<(), SchemaError> {
        match state[index] {
            1 => {
                return Err(SchemaError(format!(
                    "{} contains itself",
                    types[index].name
                )));
            }
            2 => return Ok(()),
            _ => {}
        }
        state[index] = 1;
        for field in &types[index].fields {
            if let BaseType::Nested(nested) = field.base {
                visit(types, nested, state)?;
            }
        }
        state[index] = 2;
        Ok(())
    }
    let mut state = vec![0u8; types.len()];
    for index in 0..types.len() {
        visit(types, index, &mut state)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_fields_constants_defaults_and_dependencies() {
        let text = "# comment\nstd_msgs/Header header\nfloat64[3] xyz [1, 2, 3]\nint32 FOO=3 # c\nstring<=5[<=2] names\nstring S=\"a # b\"\n\
================================================================================\n\
MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
================================================================================\n\
MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
        let schema = Schema::parse("pkg/msg/T", text).unwrap();
        let root = schema.root_type();
        assert_eq!(root.name, "pkg/msg/T");
        assert_eq!(root.fields.len(), 3);
        assert_eq!(root.fields[1].arity, Arity::Fixed(3));
        assert_eq!(root.fields[1].default.as_deref(), Some("[1, 2, 3]"));
        assert_eq!(root.fields[2].arity, Arity::Bounded(2));
        assert_eq!(root.fields[2].string_bound, Some(5));
        assert_eq!(root.constants.len(), 2);
        assert_eq!(root.constants[1].value, "\"a # b\"");
        assert_eq!(schema.find("std_msgs/Header"), Some(1));
        assert_eq!(root.fields[0].base, BaseType::Nested(1));
    }

    #[test]
    fn missing_dependency_is_an_error() {
        let error = Schema::parse("a/msg/B", "std_msgs/Header header\n").unwrap_err();
        assert!(error.0.contains("not found"), "{error}");
    }
}
