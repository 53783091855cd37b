//! `ros2msg` schema text (a root .msg definition followed by its dependencies) parsed into types.
//!
//! rosbag2 stores a schema as the root type's .msg text, then for each dependency a line of `=`
//! characters, a line `MSG: <pkg>/<Type>` and that type's .msg text. Names come in two styles
//! (`pkg/msg/Type` and the older `pkg/Type`); both are normalised to `pkg/msg/Type`. Constants
//! are parsed and kept apart from fields (they are not on the wire); default values are kept as
//! text.
//!
//! Schemas come from bag files, i.e. from outside: a type may nest at most [`MAX_DEPTH`] levels
//! deep (ROS 2's own messages nest a handful), a fixed array needs at least one element, and a
//! schema text may hold at most [`MAX_SCHEMA_LEN`] bytes, so parsing, hashing and decoding with
//! a hostile schema take bounded time and stack.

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

/// Deepest nesting of message types accepted (a field of a type is one level down).
pub const MAX_DEPTH: usize = 64;

/// Longest schema text accepted, bytes (rosbag2's largest, with every dependency, are a few KB).
pub const MAX_SCHEMA_LEN: usize = 1 << 20;

/// A root type with every type it depends on, resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct Schema {
    pub types: Vec<MessageType>,
    /// Index of the root type in `types`.
    pub root: usize,
    /// The fewest CDR bytes a value of each type takes (alignment aside), by index.
    min_sizes: Vec<usize>,
}

/// Why a schema text could not be parsed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SchemaError(pub String);

impl fmt::Display for SchemaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // the message quotes the schema's text, which may hold line breaks of any kind
        f.write_str(&self.0.replace(['\n', '\r'], " "))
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
        if text.len() > MAX_SCHEMA_LEN {
            return Err(SchemaError(format!(
                "schema text of {} bytes; at most {MAX_SCHEMA_LEN} are read",
                text.len()
            )));
        }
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
        if raw_types.is_empty() {
            // (found by fuzzing: a channel without a schema has the type name "", and a schema
            // of no types made every reader index past its end)
            return Err(SchemaError(format!(
                "no message definition (type `{root_name}`)"
            )));
        }
        resolve(raw_types)
    }

    pub fn root_type(&self) -> &MessageType {
        &self.types[self.root]
    }

    /// The fewest CDR bytes a value of type `index` takes (alignment padding aside): at least
    /// 1 for every type, so a count of elements can be checked against the bytes left before
    /// anything is allocated.
    pub fn min_wire_size(&self, index: usize) -> usize {
        self.min_sizes[index]
    }

    /// The fewest CDR bytes one element of `base` takes (at least 1).
    pub fn min_element_size(&self, base: &BaseType) -> usize {
        match base {
            BaseType::Primitive(p) => p.size().unwrap_or(4),
            BaseType::Nested(nested) => self.min_sizes[*nested],
        }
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
        // `T[0]` holds nothing: rosidl refuses it, and a type that takes no bytes would let a
        // count of elements escape the check against the bytes left
        Arity::Fixed(inside.trim().parse().ok().filter(|&n: &usize| n > 0)?)
    };
    Some((&token[..open], arity))
}

fn resolve(raw_types: Vec<RawType>) -> Result<Schema, SchemaError> {
    let index_by_name: HashMap<String, usize> = raw_types
        .iter()
        .enumerate()
        .map(|(i, t)| (t.name.clone(), i))
        .collect();
    // short name → the one type of that name, or `None` when several share it (a map, so that
    // a schema of thousands of types does not take quadratic time)
    let mut index_by_short_name: HashMap<&str, Option<usize>> = HashMap::new();
    for (i, t) in raw_types.iter().enumerate() {
        index_by_short_name
            .entry(short_name_of(&t.name))
            .and_modify(|only| *only = None)
            .or_insert(Some(i));
    }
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
        index_by_short_name.get(reference).copied().flatten()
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
    let min_sizes = check_nesting(&types)?;
    Ok(Schema {
        types,
        root: 0,
        min_sizes,
    })
}

/// A type that contains itself would make decoding recurse forever, and one nested deeper than
/// [`MAX_DEPTH`] would take as much stack: both are refused. Returns each type's minimum wire
/// size. Every type's height (the longest chain of nested types below it, itself included) is
/// checked, so no path through the schema is longer than [`MAX_DEPTH`], and this walk's own
/// recursion stops there too.
fn check_nesting(types: &[MessageType]) -> Result<Vec<usize>, SchemaError> {
    #[derive(Clone, Copy)]
    enum Mark {
        Unseen,
        OnPath,
        /// (minimum wire size, height)
        Done(usize, usize),
    }
    fn visit(
        types: &[MessageType],
        index: usize,
        depth: usize,
        marks: &mut [Mark],
    ) -> Result<(usize, usize), SchemaError> {
        match marks[index] {
            Mark::OnPath => {
                return Err(SchemaError(format!(
                    "{} contains itself",
                    types[index].name
                )));
            }
            Mark::Done(size, height) => return Ok((size, height)),
            Mark::Unseen => {}
        }
        let too_deep = || {
            SchemaError(format!(
                "{} nests types more than {MAX_DEPTH} levels deep",
                types[index].name
            ))
        };
        if depth >= MAX_DEPTH {
            return Err(too_deep());
        }
        marks[index] = Mark::OnPath;
        // a type without fields carries one placeholder byte
        let mut size = usize::from(types[index].fields.is_empty());
        let mut height = 1;
        for field in &types[index].fields {
            let element = match field.base {
                BaseType::Primitive(p) => p.size().unwrap_or(4),
                BaseType::Nested(nested) => {
                    let (nested_size, nested_height) = visit(types, nested, depth + 1, marks)?;
                    height = height.max(nested_height + 1);
                    nested_size
                }
            };
            size = size.saturating_add(match field.arity {
                Arity::Single => element,
                Arity::Fixed(n) => element.saturating_mul(n),
                Arity::Bounded(_) | Arity::Unbounded => 4,
            });
        }
        if height > MAX_DEPTH {
            return Err(too_deep());
        }
        marks[index] = Mark::Done(size, height);
        Ok((size, height))
    }
    let mut marks = vec![Mark::Unseen; types.len()];
    (0..types.len())
        .map(|index| visit(types, index, 0, &mut marks).map(|(size, _)| size))
        .collect()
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
