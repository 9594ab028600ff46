//! REP 2016 type descriptions and RIHS01 type hashes of every definition in
//! [`crate::msgdef::DEFINITIONS`], computed as `rosidl_generator_type_description`
//! does: the `.msg` is read as rosidl_adapter turns it into IDL (`char` is
//! `uint8`, `byte` is `octet`, an empty message gets the placeholder member),
//! the description of the type and of every type it references (sorted by
//! name) is serialised as JSON without default values and with rosidl's
//! separators `", "` and `": "`, and hashed with SHA-256.

use crate::msgdef::{self, ArrayKind, BaseType, MsgDefError};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;

/// `type_description_interfaces/msg/FieldType`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FieldType {
    pub type_id: u8,
    pub capacity: u64,
    pub string_capacity: u64,
    pub nested_type_name: String,
}

/// `type_description_interfaces/msg/Field`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Field {
    pub name: String,
    #[serde(rename = "type")]
    pub field_type: FieldType,
    pub default_value: String,
}

/// `type_description_interfaces/msg/IndividualTypeDescription`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct IndividualTypeDescription {
    pub type_name: String,
    pub fields: Vec<Field>,
}

/// `type_description_interfaces/msg/TypeDescription`: a type and every type
/// it references, sorted by name.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TypeDescription {
    pub type_description: IndividualTypeDescription,
    pub referenced_type_descriptions: Vec<IndividualTypeDescription>,
}

/// `FieldType` ids (type_description_interfaces/msg/FieldType.msg).
mod id {
    pub const NESTED_TYPE: u8 = 1;
    pub const ARRAY: u8 = 48;
    pub const BOUNDED_SEQUENCE: u8 = 96;
    pub const UNBOUNDED_SEQUENCE: u8 = 144;
    pub const BOUNDED_STRING: u8 = 21;
}

/// The `FieldType` id of a `.msg` primitive, after rosidl_adapter's mapping
/// to IDL (`char` -> `uint8`, `byte` -> `octet`).
fn primitive_id(p: &str) -> Option<u8> {
    Some(match p {
        "int8" => 2,
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        // `time`/`duration` are ROS 1 built-ins with no ROS 2 IDL type.
        _ => return None,
    })
}

/// `pkg/Type` -> `pkg/msg/Type`.
pub fn ros2_type_name(name: &str) -> String {
    if name.contains("/msg/") {
        return name.to_string();
    }
    match name.split_once('/') {
        Some((pkg, ty)) => format!("{pkg}/msg/{ty}"),
        None => name.to_string(),
    }
}

/// The description of `full_name` alone (`pkg/Type` or `pkg/msg/Type`).
pub fn individual(full_name: &str) -> Result<IndividualTypeDescription, MsgDefError> {
    individual_of(&msgdef::lookup(full_name)?)
}

/// The description of one parsed definition.
pub fn individual_of(def: &msgdef::MsgDef) -> Result<IndividualTypeDescription, MsgDefError> {
    let unsupported = |what: &str| MsgDefError::Parse {
        msg: def.full_name.clone(),
        line: 0,
        message: format!("`{what}` has no ROS 2 type description"),
    };
    let mut fields = Vec::with_capacity(def.fields.len().max(1));
    for f in &def.fields {
        let (base_id, string_capacity, nested) = match &f.base {
            BaseType::Primitive(p) => (primitive_id(p).ok_or_else(|| unsupported(p))?, 0, String::new()),
            BaseType::BoundedString(n) => (id::BOUNDED_STRING, *n as u64, String::new()),
            BaseType::Message(m) => (id::NESTED_TYPE, 0, ros2_type_name(m)),
        };
        let (offset, capacity) = match f.array {
            ArrayKind::Scalar => (0, 0),
            ArrayKind::Fixed(n) => (id::ARRAY, n as u64),
            ArrayKind::Bounded(n) => (id::BOUNDED_SEQUENCE, n as u64),
            ArrayKind::Unbounded => (id::UNBOUNDED_SEQUENCE, 0),
        };
        fields.push(Field {
            name: f.name.clone(),
            field_type: FieldType {
                type_id: base_id + offset,
                capacity,
                string_capacity,
                nested_type_name: nested,
            },
            default_value: f.default.clone(),
        });
    }
    if fields.is_empty() {
        // rosidl_adapter gives an empty message this one member (IDL has no empty structs).
        fields.push(Field {
            name: "structure_needs_at_least_one_member".into(),
            field_type: FieldType {
                type_id: primitive_id("uint8").unwrap_or_default(),
                capacity: 0,
                string_capacity: 0,
                nested_type_name: String::new(),
            },
            default_value: String::new(),
        });
    }
    Ok(IndividualTypeDescription {
        type_name: ros2_type_name(&def.full_name),
        fields,
    })
}

/// The full type description of `full_name`: itself and, sorted by name,
/// every type it references directly or indirectly.
pub fn describe(full_name: &str) -> Result<TypeDescription, MsgDefError> {
    close_over(individual(full_name)?, BTreeMap::new())
}

/// The full type description of service `pkg/Type` (or `pkg/srv/Type`), as
/// rosidl builds it: `request_message`, `response_message` and
/// `event_message` (a `service_msgs/ServiceEventInfo` plus at most one
/// request and one response).
pub fn describe_service(full_name: &str) -> Result<TypeDescription, MsgDefError> {
    let key = full_name.replace("/srv/", "/");
    let srv = key.replacen('/', "/srv/", 1);
    let (req, resp) = msgdef::lookup_service(&key)?;
    let nested = |name: &str, type_name: &str, type_id: u8, capacity: u64| Field {
        name: name.into(),
        field_type: FieldType {
            type_id,
            capacity,
            string_capacity: 0,
            nested_type_name: type_name.into(),
        },
        default_value: String::new(),
    };
    let (request_name, response_name, event_name) = (
        format!("{srv}_Request"),
        format!("{srv}_Response"),
        format!("{srv}_Event"),
    );
    let part = |def: &msgdef::MsgDef, name: &str| -> Result<IndividualTypeDescription, MsgDefError> {
        Ok(IndividualTypeDescription {
            type_name: name.to_string(),
            ..individual_of(def)?
        })
    };
    let event = IndividualTypeDescription {
        type_name: event_name.clone(),
        fields: vec![
            nested("info", "service_msgs/msg/ServiceEventInfo", id::NESTED_TYPE, 0),
            nested("request", &request_name, id::NESTED_TYPE + id::BOUNDED_SEQUENCE, 1),
            nested("response", &response_name, id::NESTED_TYPE + id::BOUNDED_SEQUENCE, 1),
        ],
    };
    let root = IndividualTypeDescription {
        type_name: srv.clone(),
        fields: vec![
            nested("request_message", &request_name, id::NESTED_TYPE, 0),
            nested("response_message", &response_name, id::NESTED_TYPE, 0),
            nested("event_message", &event_name, id::NESTED_TYPE, 0),
        ],
    };
    let known = BTreeMap::from([
        (request_name.clone(), part(&req, &request_name)?),
        (response_name.clone(), part(&resp, &response_name)?),
        (event_name, event),
    ]);
    close_over(root, known)
}

/// `root` with every type it references, taken from `known` or else from
/// the message definitions.
fn close_over(
    root: IndividualTypeDescription,
    mut known: BTreeMap<String, IndividualTypeDescription>,
) -> Result<TypeDescription, MsgDefError> {
    let mut referenced = BTreeMap::new();
    let mut queue: Vec<String> = nested_names(&root).collect();
    while let Some(name) = queue.pop() {
        if referenced.contains_key(&name) {
            continue;
        }
        let d = match known.remove(&name) {
            Some(d) => d,
            None => individual(&name)?,
        };
        queue.extend(nested_names(&d));
        referenced.insert(name, d);
    }
    Ok(TypeDescription {
        type_description: root,
        referenced_type_descriptions: referenced.into_values().collect(),
    })
}

fn nested_names(d: &IndividualTypeDescription) -> impl Iterator<Item = String> + '_ {
    d.fields
        .iter()
        .filter(|f| !f.field_type.nested_type_name.is_empty())
        .map(|f| f.field_type.nested_type_name.clone())
}

/// What the hash covers: the description without default values.
#[derive(Serialize)]
struct HashedDescription<'a> {
    type_description: HashedIndividual<'a>,
    referenced_type_descriptions: Vec<HashedIndividual<'a>>,
}

#[derive(Serialize)]
struct HashedIndividual<'a> {
    type_name: &'a str,
    fields: Vec<HashedField<'a>>,
}

#[derive(Serialize)]
struct HashedField<'a> {
    name: &'a str,
    #[serde(rename = "type")]
    field_type: &'a FieldType,
}

impl<'a> From<&'a IndividualTypeDescription> for HashedIndividual<'a> {
    fn from(d: &'a IndividualTypeDescription) -> Self {
        HashedIndividual {
            type_name: &d.type_name,
            fields: d
                .fields
                .iter()
                .map(|f| HashedField {
                    name: &f.name,
                    field_type: &f.field_type,
                })
                .collect(),
        }
    }
}

/// Python's `json.dumps(..., separators=(", ", ": "))`, which rosidl's
/// hasher uses (and rcl's C hasher reproduces).
struct RosidlFormatter;

impl serde_json::ser::Formatter for RosidlFormatter {
    fn begin_array_value<W: ?Sized + std::io::Write>(&mut self, w: &mut W, first: bool) -> std::io::Result<()> {
        if first {
            Ok(())
        } else {
            w.write_all(b", ")
        }
    }
    fn begin_object_key<W: ?Sized + std::io::Write>(&mut self, w: &mut W, first: bool) -> std::io::Result<()> {
        if first {
            Ok(())
        } else {
            w.write_all(b", ")
        }
    }
    fn begin_object_value<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        w.write_all(b": ")
    }
}

impl TypeDescription {
    /// The exact text rosidl hashes.
    pub fn hashable_json(&self) -> String {
        let h = HashedDescription {
            type_description: (&self.type_description).into(),
            referenced_type_descriptions: self.referenced_type_descriptions.iter().map(Into::into).collect(),
        };
        let mut out = Vec::new();
        let mut ser = serde_json::Serializer::with_formatter(&mut out, RosidlFormatter);
        h.serialize(&mut ser).expect("serialising to memory cannot fail");
        // Names are ASCII (checked by the parser), so this is what ensure_ascii gives.
        String::from_utf8(out).expect("serde_json writes UTF-8")
    }

    /// `RIHS01_<sha256 hex>`.
    pub fn type_hash(&self) -> String {
        let digest = Sha256::digest(self.hashable_json().as_bytes());
        let mut s = String::with_capacity(7 + 64);
        s.push_str("RIHS01_");
        for b in digest {
            s.push_str(&format!("{b:02x}"));
        }
        s
    }
}

/// The RIHS01 hash of message `full_name` (`pkg/Type` or `pkg/msg/Type`).
pub fn type_hash(full_name: &str) -> Result<String, MsgDefError> {
    Ok(describe(full_name)?.type_hash())
}

/// The RIHS01 hash of service `full_name` (`pkg/Type` or `pkg/srv/Type`).
pub fn service_type_hash(full_name: &str) -> Result<String, MsgDefError> {
    Ok(describe_service(full_name)?.type_hash())
}

/// One `.msg`/`.srv` source: type name, encoding, text.
type TypeSourceEntry = (String, &'static str, String);

/// The `type_description_interfaces/srv/GetTypeDescription` service of a
/// node: the descriptions (and `.msg`/`.srv` sources) of the types its
/// endpoints use, looked up by hash as rcl's does.
#[derive(Debug, Clone, Default)]
pub struct TypeRegistry {
    /// hash -> (type name, description, sources as `(type name, encoding, text)`).
    types: BTreeMap<String, (String, TypeDescription, Vec<TypeSourceEntry>)>,
}

impl TypeRegistry {
    /// Registers message `pkg/Type`; returns its hash.
    pub fn add_message(&mut self, full_name: &str) -> Result<String, MsgDefError> {
        self.add(describe(full_name)?, "msg")
    }

    /// Registers service `pkg/Type`; returns its hash.
    pub fn add_service(&mut self, full_name: &str) -> Result<String, MsgDefError> {
        self.add(describe_service(full_name)?, "srv")
    }

    fn add(&mut self, d: TypeDescription, encoding: &'static str) -> Result<String, MsgDefError> {
        let hash = d.type_hash();
        let root = d.type_description.type_name.clone();
        let mut sources = Vec::new();
        let root_text = match encoding {
            "srv" => msgdef::SERVICES
                .iter()
                .find(|(n, _)| root.replacen("/srv/", "/", 1) == *n)
                .map(|(_, t)| t.to_string()),
            _ => msgdef::lookup(&root).ok().map(|m| m.text.to_string()),
        };
        if let Some(text) = root_text {
            sources.push((root.clone(), encoding, text));
        }
        for r in &d.referenced_type_descriptions {
            if let Ok(m) = msgdef::lookup(&r.type_name) {
                sources.push((r.type_name.clone(), "msg", m.text.to_string()));
            }
        }
        self.types.insert(hash.clone(), (root, d, sources));
        Ok(hash)
    }

    /// The answer to a request for `type_name` (may be empty) with `type_hash`:
    /// the description and, if asked, the sources; or why not.
    #[allow(
        clippy::type_complexity,
        reason = "the description and its sources, as the service returns them"
    )]
    pub fn lookup(
        &self,
        type_name: &str,
        type_hash: &str,
        include_sources: bool,
    ) -> Result<(TypeDescription, Vec<(String, &'static str, String)>), String> {
        let (name, d, sources) = self
            .types
            .get(type_hash)
            .ok_or_else(|| format!("Type with hash {type_hash} not currently in use by this node"))?;
        if !type_name.is_empty() && type_name != name {
            return Err(format!("type hash {type_hash} is that of {name}, not {type_name}"));
        }
        Ok((d.clone(), if include_sources { sources.clone() } else { Vec::new() }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Published by the Jazzy wheels (share/<pkg>/msg/<Type>.json).
    const GOLDEN: [(&str, &str); 4] = [
        (
            "builtin_interfaces/msg/Time",
            "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
        ),
        (
            "rosgraph_msgs/msg/Clock",
            "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
        ),
        (
            "std_msgs/msg/Float64",
            "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a",
        ),
        (
            "std_msgs/msg/Header",
            "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
        ),
    ];

    #[test]
    fn known_hashes() {
        for (name, hash) in GOLDEN {
            assert_eq!(type_hash(name).unwrap(), hash, "{name}");
        }
    }

    #[test]
    fn service_hashes() {
        // std_srvs/srv/Trigger.json and type_description_interfaces/srv/GetTypeDescription.json of the Jazzy wheels.
        assert_eq!(
            service_type_hash("std_srvs/srv/Trigger").unwrap(),
            "RIHS01_eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f"
        );
        assert_eq!(
            service_type_hash("type_description_interfaces/GetTypeDescription").unwrap(),
            "RIHS01_69b9c19c1021405984cc60dbbb1edceb147a6538b411d812ba6afabeed962cd5"
        );
    }

    #[test]
    fn every_definition_has_a_description_and_hash() {
        for (name, _) in msgdef::DEFINITIONS {
            let d = describe(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            let names: Vec<_> = d.referenced_type_descriptions.iter().map(|r| &r.type_name).collect();
            assert!(names.windows(2).all(|w| w[0] < w[1]), "{name}: references not sorted");
            assert!(d.type_hash().starts_with("RIHS01_") && d.type_hash().len() == 71);
        }
    }

    #[test]
    fn field_type_ids_follow_rosidl() {
        let p = msgdef::parse(
            "x/Y",
            "float64[3] a\nuint8[<=4] b 1\nstring<=8[] c\nchar d\nbyte e\nY[2] f\n",
        )
        .unwrap();
        let ids: Vec<_> = individual_of(&p)
            .unwrap()
            .fields
            .iter()
            .map(|f| {
                (
                    f.field_type.type_id,
                    f.field_type.capacity,
                    f.field_type.string_capacity,
                )
            })
            .collect();
        assert_eq!(
            ids,
            [
                (11 + 48, 3, 0),
                (3 + 96, 4, 0),
                (21 + 144, 0, 8),
                (3, 0, 0),
                (16, 0, 0),
                (1 + 48, 2, 0)
            ]
        );
        let empty = individual_of(&msgdef::parse("x/Empty", "# nothing\n").unwrap()).unwrap();
        assert_eq!(empty.fields[0].name, "structure_needs_at_least_one_member");
        let d = describe("gearbox_msgs/MeshStates").unwrap();
        let t = |n: &str| {
            d.type_description
                .fields
                .iter()
                .find(|f| f.name == n)
                .unwrap()
                .field_type
                .clone()
        };
        assert_eq!(t("header").type_id, 1);
        assert_eq!(t("header").nested_type_name, "std_msgs/msg/Header");
        assert_eq!(t("sun_state").type_id, 3 + 144);
        assert_eq!(t("sun_radial_gap_closed").type_id, 15 + 144);
        assert_eq!(t("sun_radial_gap_m").type_id, 11);
        let json = d.hashable_json();
        assert!(json.starts_with(r#"{"type_description": {"type_name": "gearbox_msgs/msg/MeshStates", "fields": [{"name": "header", "type": {"type_id": 1, "capacity": 0"#));
        assert!(!json.contains("default_value"));
    }
}
