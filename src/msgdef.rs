//! ROS 2 `.msg` definitions: the `gearbox_msgs` files of `msg/` (embedded,
//! so they are the single source of truth) and the standard ones they and
//! the node use. Parses them into field lists (for checking wire types
//! against the files) and builds the self-contained `ros2msg` schema text
//! that rosbag2 stores in MCAP (definition, then every dependency after an
//! 80-character `=` line and `MSG: pkg/Type`).

use thiserror::Error;

/// Errors of the message-definition area.
#[derive(Debug, Error, PartialEq)]
pub enum MsgDefError {
    #[error("{msg}: line {line}: {message}")]
    Parse { msg: String, line: usize, message: String },
    #[error("unknown message type `{0}`")]
    Unknown(String),
}

/// Array-ness of a field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ArrayKind {
    Scalar,
    Unbounded,
    Fixed(usize),
    Bounded(usize),
}

/// A field's element type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BaseType {
    /// `bool`, `float64`, `string`, ... (bounded strings keep their bound).
    Primitive(&'static str),
    BoundedString(usize),
    /// `pkg/Type`, fully qualified.
    Message(String),
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub base: BaseType,
    pub array: ArrayKind,
    /// The default value as written after the name (empty if none).
    pub default: String,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Constant {
    pub name: String,
    pub ty: &'static str,
    pub value: String,
}

/// One parsed definition.
#[derive(Debug, Clone, PartialEq)]
pub struct MsgDef {
    /// `pkg/Type`.
    pub full_name: String,
    pub fields: Vec<Field>,
    pub constants: Vec<Constant>,
    /// The text as written (what the schema carries).
    pub text: &'static str,
}

const PRIMITIVES: [&str; 17] = [
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "string", "wstring", "duration", "time",
];

/// A standard definition as shipped with ROS 2 Jazzy, from `src/ros/jazzy/<pkg>/<Type>.msg`.
macro_rules! jazzy {
    ($name:literal) => {
        include_str!(concat!("ros/jazzy/", $name, ".msg"))
    };
}

/// Every definition known to the program: `(pkg/Type, text)`.
pub const DEFINITIONS: &[(&str, &str)] = &[
    ("gearbox_msgs/ToothForces", include_str!("../msg/msg/ToothForces.msg")),
    ("gearbox_msgs/BearingLoads", include_str!("../msg/msg/BearingLoads.msg")),
    ("gearbox_msgs/MeshStates", include_str!("../msg/msg/MeshStates.msg")),
    ("gearbox_msgs/GearboxState", include_str!("../msg/msg/GearboxState.msg")),
    ("gearbox_msgs/Vibration", include_str!("../msg/msg/Vibration.msg")),
    ("gearbox_msgs/Accelerometers", include_str!("../msg/msg/Accelerometers.msg")),
    ("gearbox_msgs/Tacho", include_str!("../msg/msg/Tacho.msg")),
    ("gearbox_msgs/Fault", include_str!("../msg/msg/Fault.msg")),
    ("gearbox_msgs/FaultState", include_str!("../msg/msg/FaultState.msg")),
    ("gearbox_msgs/MeshTeeth", include_str!("../msg/msg/MeshTeeth.msg")),
    ("gearbox_msgs/ToothContacts", include_str!("../msg/msg/ToothContacts.msg")),
    // Standard interfaces (field lists as in ROS 2 Humble/Jazzy).
    ("builtin_interfaces/Time", "# Time since the epoch (ROS time).\nint32 sec\nuint32 nanosec\n"),
    ("std_msgs/Header", "# Standard metadata for higher-level stamped data types.\nbuiltin_interfaces/Time stamp\nstring frame_id\n"),
    ("std_msgs/Float64", "float64 data\n"),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Wrench", "# A wrench: force and torque.\nVector3  force\nVector3  torque\n"),
    ("rosgraph_msgs/Clock", "# Simulation time for /clock.\nbuiltin_interfaces/Time clock\n"),
    ("diagnostic_msgs/KeyValue", "string key\nstring value\n"),
    (
        "diagnostic_msgs/DiagnosticStatus",
        "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n",
    ),
    ("diagnostic_msgs/DiagnosticArray", "std_msgs/Header header\nDiagnosticStatus[] status\n"),
    // What the services' REP 2016 descriptions reference (`~/get_type_description`, service hashes).
    (
        "service_msgs/ServiceEventInfo",
        "uint8 REQUEST_SENT = 0\nuint8 REQUEST_RECEIVED = 1\nuint8 RESPONSE_SENT = 2\nuint8 RESPONSE_RECEIVED = 3\nuint8 event_type\nbuiltin_interfaces/Time stamp\nchar[16] client_gid\nint64 sequence_number\n",
    ),
    (
        "type_description_interfaces/FieldType",
        "uint8 type_id 0\nuint64 capacity\nuint64 string_capacity\nstring<=255 nested_type_name\n",
    ),
    ("type_description_interfaces/Field", "string name\nFieldType type\nstring default_value\n"),
    ("type_description_interfaces/IndividualTypeDescription", "string<=255 type_name\nField[] fields\n"),
    (
        "type_description_interfaces/TypeDescription",
        "IndividualTypeDescription type_description\nIndividualTypeDescription[] referenced_type_descriptions\n",
    ),
    ("type_description_interfaces/TypeSource", "string type_name\nstring encoding\nstring raw_file_contents\n"),
    ("type_description_interfaces/KeyValue", "string key\nstring value\n"),
    // RViz/Foxglove markers and /tf: the Jazzy files verbatim (src/ros/jazzy).
    ("visualization_msgs/MarkerArray", jazzy!("visualization_msgs/MarkerArray")),
    ("visualization_msgs/Marker", jazzy!("visualization_msgs/Marker")),
    ("visualization_msgs/UVCoordinate", jazzy!("visualization_msgs/UVCoordinate")),
    ("visualization_msgs/MeshFile", jazzy!("visualization_msgs/MeshFile")),
    ("sensor_msgs/CompressedImage", jazzy!("sensor_msgs/CompressedImage")),
    ("std_msgs/ColorRGBA", jazzy!("std_msgs/ColorRGBA")),
    ("builtin_interfaces/Duration", jazzy!("builtin_interfaces/Duration")),
    ("geometry_msgs/Pose", jazzy!("geometry_msgs/Pose")),
    ("geometry_msgs/Point", jazzy!("geometry_msgs/Point")),
    ("geometry_msgs/Quaternion", jazzy!("geometry_msgs/Quaternion")),
    ("geometry_msgs/Transform", jazzy!("geometry_msgs/Transform")),
    ("geometry_msgs/TransformStamped", jazzy!("geometry_msgs/TransformStamped")),
    ("tf2_msgs/TFMessage", jazzy!("tf2_msgs/TFMessage")),
];

/// Every service definition known to the program: `(pkg/Type, text)`,
/// request and response parted by `---`.
pub const SERVICES: &[(&str, &str)] = &[
    ("gearbox_msgs/InjectFault", include_str!("../msg/srv/InjectFault.srv")),
    ("gearbox_msgs/ClearFaults", include_str!("../msg/srv/ClearFaults.srv")),
    ("std_srvs/Trigger", "---\nbool success\nstring message\n"),
    (
        "type_description_interfaces/GetTypeDescription",
        "string type_name\nstring type_hash\nbool include_type_sources true\n---\nbool successful\nstring failure_reason\nTypeDescription type_description\nTypeSource[] type_sources\nKeyValue[] extra_information\n",
    ),
];

/// The request and response definitions of service `pkg/Type` (also
/// `pkg/srv/Type`), parsed as messages `pkg/Type_Request` and `pkg/Type_Response`.
pub fn lookup_service(full_name: &str) -> Result<(MsgDef, MsgDef), MsgDefError> {
    let key = full_name.replace("/srv/", "/");
    let (_, text) = SERVICES
        .iter()
        .find(|(n, _)| *n == key)
        .ok_or_else(|| MsgDefError::Unknown(full_name.to_string()))?;
    let (request, response) = text.split_once("---\n").ok_or_else(|| MsgDefError::Parse {
        msg: key.clone(),
        line: 0,
        message: "no `---` between request and response".into(),
    })?;
    Ok((
        parse(&format!("{key}_Request"), request)?,
        parse(&format!("{key}_Response"), response)?,
    ))
}

/// Looks up and parses `pkg/Type` (also accepts `pkg/msg/Type`).
pub fn lookup(full_name: &str) -> Result<MsgDef, MsgDefError> {
    let key = full_name.replace("/msg/", "/");
    let (_, text) = DEFINITIONS
        .iter()
        .find(|(n, _)| *n == key)
        .ok_or_else(|| MsgDefError::Unknown(full_name.to_string()))?;
    parse(&key, text)
}

/// Parses one `.msg` text; `full_name` is `pkg/Type` (its package
/// qualifies relative type names).
pub fn parse(full_name: &str, text: &'static str) -> Result<MsgDef, MsgDefError> {
    let pkg = full_name.split('/').next().unwrap_or_default();
    let err = |line: usize, message: String| MsgDefError::Parse {
        msg: full_name.to_string(),
        line,
        message,
    };
    let mut fields = Vec::new();
    let mut constants = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or_default().trim();
        if line.is_empty() {
            continue;
        }
        let (ty, rest) = line
            .split_once(char::is_whitespace)
            .ok_or_else(|| err(i + 1, format!("`{line}` has no field name")))?;
        let rest = rest.trim();
        if let Some((name, value)) = rest.split_once('=') {
            let prim = PRIMITIVES
                .iter()
                .find(|p| **p == ty)
                .ok_or_else(|| err(i + 1, format!("constant of non-primitive type `{ty}`")))?;
            constants.push(Constant {
                name: name.trim().to_string(),
                ty: prim,
                value: value.trim().to_string(),
            });
            continue;
        }
        // A default value may follow the name; the name is the first word.
        let (name, default) = match rest.split_once(char::is_whitespace) {
            Some((n, d)) => (n.to_string(), d.trim().to_string()),
            None => (rest.to_string(), String::new()),
        };
        let (elem, array) = match ty.find('[') {
            None => (ty, ArrayKind::Scalar),
            Some(b) => {
                let inner = ty[b + 1..]
                    .strip_suffix(']')
                    .ok_or_else(|| err(i + 1, format!("bad array type `{ty}`")))?;
                let kind = if inner.is_empty() {
                    ArrayKind::Unbounded
                } else if let Some(n) = inner.strip_prefix("<=") {
                    ArrayKind::Bounded(n.parse().map_err(|_| err(i + 1, format!("bad bound in `{ty}`")))?)
                } else {
                    ArrayKind::Fixed(inner.parse().map_err(|_| err(i + 1, format!("bad size in `{ty}`")))?)
                };
                (&ty[..b], kind)
            }
        };
        let base = if let Some(n) = elem.strip_prefix("string<=") {
            BaseType::BoundedString(
                n.parse()
                    .map_err(|_| err(i + 1, format!("bad string bound `{elem}`")))?,
            )
        } else if let Some(p) = PRIMITIVES.iter().find(|p| **p == elem) {
            BaseType::Primitive(p)
        } else if elem == "Header" {
            BaseType::Message("std_msgs/Header".into())
        } else if elem.contains('/') {
            BaseType::Message(elem.replace("/msg/", "/"))
        } else {
            BaseType::Message(format!("{pkg}/{elem}"))
        };
        if !name.chars().next().is_some_and(|c| c.is_ascii_lowercase())
            || !name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        {
            return Err(err(i + 1, format!("field name `{name}` is not lower_snake_case")));
        }
        fields.push(Field {
            name,
            base,
            array,
            default,
        });
    }
    Ok(MsgDef {
        full_name: full_name.to_string(),
        fields,
        constants,
        text,
    })
}

/// The rosbag2 `ros2msg` schema text of `full_name`: its definition, then
/// each dependency once, depth first, as
/// `\n================================================================================\nMSG: pkg/Type\n<text>`.
pub fn schema_text(full_name: &str) -> Result<String, MsgDefError> {
    let root = lookup(full_name)?;
    let mut out = root.text.trim_end().to_string();
    let mut seen = vec![root.full_name.clone()];
    let mut stack: Vec<String> = deps(&root).into_iter().rev().collect();
    while let Some(name) = stack.pop() {
        if seen.contains(&name) {
            continue;
        }
        let def = lookup(&name)?;
        out.push('\n');
        out.push_str(&"=".repeat(80));
        out.push_str("\nMSG: ");
        out.push_str(&name);
        out.push('\n');
        out.push_str(def.text.trim_end());
        seen.push(name);
        stack.extend(deps(&def).into_iter().rev());
    }
    out.push('\n');
    Ok(out)
}

fn deps(def: &MsgDef) -> Vec<String> {
    def.fields
        .iter()
        .filter_map(|f| match &f.base {
            BaseType::Message(m) => Some(m.clone()),
            _ => None,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_known_definition_parses_and_resolves() {
        for (name, _) in DEFINITIONS {
            let s = schema_text(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(!s.is_empty());
        }
    }

    #[test]
    fn schema_appends_dependencies_once() {
        let s = schema_text("gearbox_msgs/msg/ToothForces").unwrap();
        let sep = format!("\n{}\nMSG: ", "=".repeat(80));
        assert_eq!(s.matches(&format!("{sep}std_msgs/Header\n")).count(), 1);
        assert_eq!(s.matches(&format!("{sep}builtin_interfaces/Time\n")).count(), 1);
        assert!(s.starts_with("# Tooth forces"));
        let d = schema_text("diagnostic_msgs/DiagnosticArray").unwrap();
        assert!(d.contains("MSG: diagnostic_msgs/DiagnosticStatus") && d.contains("MSG: diagnostic_msgs/KeyValue"));
    }

    #[test]
    fn arrays_constants_and_relative_names() {
        let m = lookup("gearbox_msgs/MeshStates").unwrap();
        assert_eq!(
            m.constants
                .iter()
                .map(|c| (c.name.as_str(), c.value.as_str()))
                .collect::<Vec<_>>(),
            [("SEPARATED", "0"), ("DRIVE", "1"), ("BACK", "2"), ("WEDGED", "3")]
        );
        assert_eq!(
            m.fields[0],
            Field {
                name: "header".into(),
                base: BaseType::Message("std_msgs/Header".into()),
                array: ArrayKind::Scalar,
                default: String::new(),
            }
        );
        assert_eq!(m.fields[1].array, ArrayKind::Unbounded);
        let w = lookup("geometry_msgs/Wrench").unwrap();
        assert_eq!(w.fields[0].base, BaseType::Message("geometry_msgs/Vector3".into()));
        let p = parse("x/Y", "float64[3] a\nuint8[<=4] b 1\nstring<=8 c\n").unwrap();
        assert_eq!(p.fields[0].array, ArrayKind::Fixed(3));
        assert_eq!(p.fields[1].array, ArrayKind::Bounded(4));
        assert_eq!(p.fields[1].default, "1");
        assert_eq!(p.fields[2].base, BaseType::BoundedString(8));
        assert!(parse("x/Y", "float64 BadName\n").is_err());
        assert!(matches!(lookup("nope/Nope"), Err(MsgDefError::Unknown(_))));
    }

    #[test]
    fn every_msg_file_is_embedded_and_listed_in_cmake() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/msg");
        let cmake = std::fs::read_to_string(format!("{dir}/CMakeLists.txt")).unwrap();
        let mut n = 0;
        for e in std::fs::read_dir(format!("{dir}/msg")).unwrap() {
            let path = e.unwrap().path();
            let stem = path.file_stem().unwrap().to_str().unwrap().to_string();
            let text = std::fs::read_to_string(&path).unwrap();
            let def = lookup(&format!("gearbox_msgs/{stem}")).unwrap_or_else(|e| panic!("{stem} not embedded: {e}"));
            assert_eq!(def.text, text, "{stem}: embedded text differs from the file");
            assert!(
                cmake.contains(&format!("\"msg/{stem}.msg\"")),
                "{stem} missing from CMakeLists.txt"
            );
            n += 1;
        }
        assert_eq!(
            n,
            DEFINITIONS
                .iter()
                .filter(|(k, _)| k.starts_with("gearbox_msgs/"))
                .count()
        );
        let mut n = 0;
        for e in std::fs::read_dir(format!("{dir}/srv")).unwrap() {
            let path = e.unwrap().path();
            let stem = path.file_stem().unwrap().to_str().unwrap().to_string();
            let text = std::fs::read_to_string(&path).unwrap();
            let key = format!("gearbox_msgs/{stem}");
            let (_, embedded) = SERVICES
                .iter()
                .find(|(k, _)| *k == key)
                .unwrap_or_else(|| panic!("{stem}.srv not embedded"));
            assert_eq!(*embedded, text, "{stem}: embedded text differs from the file");
            lookup_service(&key).unwrap_or_else(|e| panic!("{stem}: {e}"));
            assert!(
                cmake.contains(&format!("\"srv/{stem}.srv\"")),
                "{stem}.srv missing from CMakeLists.txt"
            );
            n += 1;
        }
        assert_eq!(
            n,
            SERVICES.iter().filter(|(k, _)| k.starts_with("gearbox_msgs/")).count()
        );
    }
}
