//! Proves that a wire type matches its `.msg` definition: serialising an
//! example through a recording `serde::Serializer` yields the field names,
//! primitive types, array kinds and nesting exactly as serde (and so the CDR
//! encoder) sees them; these are compared with the parsed definition.

use crate::msgdef::{self, ArrayKind, BaseType};
use serde::ser::{self, Serialize};
use std::fmt;

/// A field as serde produced it.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedField {
    pub name: String,
    pub ty: RecordedType,
    pub array: ArrayKind,
}

#[derive(Debug, Clone, PartialEq)]
pub enum RecordedType {
    Primitive(&'static str),
    /// A nested struct: its Rust name (= the ROS type name) and fields.
    Struct(&'static str, Vec<RecordedField>),
}

#[derive(Debug)]
pub struct RecordError(String);
impl fmt::Display for RecordError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for RecordError {}
impl ser::Error for RecordError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        RecordError(msg.to_string())
    }
}

/// Records the structure of `value` (a struct).
pub fn record<T: Serialize>(value: &T) -> Result<(&'static str, Vec<RecordedField>), RecordError> {
    match value.serialize(Recorder)? {
        (RecordedType::Struct(n, f), ArrayKind::Scalar) => Ok((n, f)),
        other => Err(RecordError(format!("not a struct: {other:?}"))),
    }
}

struct Recorder;
type Out = (RecordedType, ArrayKind);

fn prim(p: &'static str) -> Result<Out, RecordError> {
    Ok((RecordedType::Primitive(p), ArrayKind::Scalar))
}

struct StructRec {
    name: &'static str,
    fields: Vec<RecordedField>,
}
struct SeqRec {
    fixed: Option<usize>,
    elem: Option<RecordedType>,
}

impl ser::Serializer for Recorder {
    type Ok = Out;
    type Error = RecordError;
    type SerializeSeq = SeqRec;
    type SerializeTuple = SeqRec;
    type SerializeTupleStruct = ser::Impossible<Out, RecordError>;
    type SerializeTupleVariant = ser::Impossible<Out, RecordError>;
    type SerializeMap = ser::Impossible<Out, RecordError>;
    type SerializeStruct = StructRec;
    type SerializeStructVariant = ser::Impossible<Out, RecordError>;

    fn serialize_bool(self, _: bool) -> Result<Out, RecordError> {
        prim("bool")
    }
    fn serialize_i8(self, _: i8) -> Result<Out, RecordError> {
        prim("int8")
    }
    fn serialize_i16(self, _: i16) -> Result<Out, RecordError> {
        prim("int16")
    }
    fn serialize_i32(self, _: i32) -> Result<Out, RecordError> {
        prim("int32")
    }
    fn serialize_i64(self, _: i64) -> Result<Out, RecordError> {
        prim("int64")
    }
    fn serialize_u8(self, _: u8) -> Result<Out, RecordError> {
        prim("uint8")
    }
    fn serialize_u16(self, _: u16) -> Result<Out, RecordError> {
        prim("uint16")
    }
    fn serialize_u32(self, _: u32) -> Result<Out, RecordError> {
        prim("uint32")
    }
    fn serialize_u64(self, _: u64) -> Result<Out, RecordError> {
        prim("uint64")
    }
    fn serialize_f32(self, _: f32) -> Result<Out, RecordError> {
        prim("float32")
    }
    fn serialize_f64(self, _: f64) -> Result<Out, RecordError> {
        prim("float64")
    }
    fn serialize_char(self, _: char) -> Result<Out, RecordError> {
        Err(RecordError("char has no ROS 2 equivalent".into()))
    }
    fn serialize_str(self, _: &str) -> Result<Out, RecordError> {
        prim("string")
    }
    fn serialize_bytes(self, _: &[u8]) -> Result<Out, RecordError> {
        Ok((RecordedType::Primitive("uint8"), ArrayKind::Unbounded))
    }
    fn serialize_none(self) -> Result<Out, RecordError> {
        Err(RecordError("Option has no ROS 2 equivalent".into()))
    }
    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<Out, RecordError> {
        Err(RecordError("Option has no ROS 2 equivalent".into()))
    }
    fn serialize_unit(self) -> Result<Out, RecordError> {
        Err(RecordError("unit".into()))
    }
    fn serialize_unit_struct(self, n: &'static str) -> Result<Out, RecordError> {
        Err(RecordError(format!("unit struct {n}")))
    }
    fn serialize_unit_variant(self, n: &'static str, _: u32, _: &'static str) -> Result<Out, RecordError> {
        Err(RecordError(format!("enum {n}")))
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(self, _: &'static str, v: &T) -> Result<Out, RecordError> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        n: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<Out, RecordError> {
        Err(RecordError(format!("enum {n}")))
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<SeqRec, RecordError> {
        Ok(SeqRec {
            fixed: None,
            elem: None,
        })
    }
    fn serialize_tuple(self, len: usize) -> Result<SeqRec, RecordError> {
        Ok(SeqRec {
            fixed: Some(len),
            elem: None,
        })
    }
    fn serialize_tuple_struct(self, n: &'static str, _: usize) -> Result<Self::SerializeTupleStruct, RecordError> {
        Err(RecordError(format!("tuple struct {n}")))
    }
    fn serialize_tuple_variant(
        self,
        n: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, RecordError> {
        Err(RecordError(format!("enum {n}")))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, RecordError> {
        Err(RecordError("map".into()))
    }
    fn serialize_struct(self, name: &'static str, _: usize) -> Result<StructRec, RecordError> {
        Ok(StructRec {
            name,
            fields: Vec::new(),
        })
    }
    fn serialize_struct_variant(
        self,
        n: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, RecordError> {
        Err(RecordError(format!("enum {n}")))
    }
}

impl ser::SerializeStruct for StructRec {
    type Ok = Out;
    type Error = RecordError;
    fn serialize_field<T: ?Sized + Serialize>(&mut self, key: &'static str, value: &T) -> Result<(), RecordError> {
        let (ty, array) = value.serialize(Recorder)?;
        self.fields.push(RecordedField {
            name: key.to_string(),
            ty,
            array,
        });
        Ok(())
    }
    fn end(self) -> Result<Out, RecordError> {
        Ok((RecordedType::Struct(self.name, self.fields), ArrayKind::Scalar))
    }
}

impl SeqRec {
    fn element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), RecordError> {
        let (ty, array) = value.serialize(Recorder)?;
        if array != ArrayKind::Scalar {
            return Err(RecordError("nested arrays have no ROS 2 equivalent".into()));
        }
        if self.elem.is_none() {
            self.elem = Some(ty);
        }
        Ok(())
    }
    fn finish(self) -> Result<Out, RecordError> {
        let ty = self
            .elem
            .ok_or_else(|| RecordError("empty array in the example: its element type is unknown".into()))?;
        Ok((ty, self.fixed.map(ArrayKind::Fixed).unwrap_or(ArrayKind::Unbounded)))
    }
}

impl ser::SerializeSeq for SeqRec {
    type Ok = Out;
    type Error = RecordError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), RecordError> {
        self.element(value)
    }
    fn end(self) -> Result<Out, RecordError> {
        self.finish()
    }
}

impl ser::SerializeTuple for SeqRec {
    type Ok = Out;
    type Error = RecordError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, value: &T) -> Result<(), RecordError> {
        self.element(value)
    }
    fn end(self) -> Result<Out, RecordError> {
        self.finish()
    }
}

/// Compares recorded fields with the definition of `full_name` (and its
/// nested types); returns every mismatch.
pub fn compare(full_name: &str, fields: &[RecordedField]) -> Vec<String> {
    let mut problems = Vec::new();
    compare_into(full_name, fields, &mut problems);
    problems
}

/// Compares the recorded request and response of service `full_name`
/// (`pkg/Type`) with its `.srv` definition; returns every mismatch.
pub fn compare_service(full_name: &str, request: &[RecordedField], response: &[RecordedField]) -> Vec<String> {
    let mut problems = Vec::new();
    match msgdef::lookup_service(full_name) {
        Ok((req, resp)) => {
            compare_def(&req, request, &mut problems);
            compare_def(&resp, response, &mut problems);
        }
        Err(e) => problems.push(e.to_string()),
    }
    problems
}

fn compare_into(full_name: &str, fields: &[RecordedField], problems: &mut Vec<String>) {
    match msgdef::lookup(full_name) {
        Ok(d) => compare_def(&d, fields, problems),
        Err(e) => problems.push(e.to_string()),
    }
}

fn compare_def(def: &msgdef::MsgDef, fields: &[RecordedField], problems: &mut Vec<String>) {
    let full_name = def.full_name.as_str();
    if def.fields.len() != fields.len() {
        problems.push(format!(
            "{full_name}: {} fields in the definition, {} in the Rust type",
            def.fields.len(),
            fields.len()
        ));
    }
    for (i, (d, r)) in def.fields.iter().zip(fields).enumerate() {
        let at = format!("{full_name} field {i}");
        if d.name != r.name {
            problems.push(format!(
                "{at}: named `{}` in the definition, `{}` in the Rust type",
                d.name, r.name
            ));
        }
        if d.array != r.array {
            problems.push(format!("{at} `{}`: array {:?} vs {:?}", d.name, d.array, r.array));
        }
        match (&d.base, &r.ty) {
            (BaseType::Primitive(p), RecordedType::Primitive(q)) => {
                // `byte` and `char` are uint8 on the wire.
                let p = if matches!(*p, "byte" | "char") { "uint8" } else { p };
                if p != *q {
                    problems.push(format!("{at} `{}`: type {p} vs {q}", d.name));
                }
            }
            (BaseType::Message(m), RecordedType::Struct(rust_name, sub)) => {
                if m.rsplit('/').next() != Some(rust_name) {
                    problems.push(format!("{at} `{}`: type {m} vs Rust struct {rust_name}", d.name));
                }
                compare_into(m, sub, problems);
            }
            (a, b) => problems.push(format!("{at} `{}`: type {a:?} vs {b:?}", d.name)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::wire::*;

    fn check<T: Message>() {
        let (_, fields) = record(&T::example()).unwrap();
        let problems = compare(T::TYPE_NAME, &fields);
        assert!(problems.is_empty(), "{}:\n{}", T::TYPE_NAME, problems.join("\n"));
    }

    #[test]
    fn every_wire_type_matches_its_msg_definition() {
        check::<ToothForces>();
        check::<BearingLoads>();
        check::<MeshStates>();
        check::<GearboxState>();
        check::<Vibration>();
        check::<Accelerometers>();
        check::<Tacho>();
        check::<Header>();
        check::<Float64>();
        check::<Wrench>();
        check::<Clock>();
        check::<DiagnosticArray>();
        check::<MarkerArray>();
        check::<TFMessage>();
        use crate::ros::faults::*;
        check::<FaultMsg>();
        check::<FaultState>();
        check::<MeshTeethMsg>();
        check::<ToothContactsMsg>();
        fn fields<T: Serialize>(v: &T) -> Vec<RecordedField> {
            record(v).unwrap().1
        }
        let inject = compare_service(
            "gearbox_msgs/InjectFault",
            &fields(&InjectFaultRequest {
                fault: FaultMsg::example(),
            }),
            &fields(&InjectFaultResponse {
                fault: FaultMsg::example(),
                ..Default::default()
            }),
        );
        assert!(inject.is_empty(), "{}", inject.join("\n"));
        let clear = compare_service(
            "gearbox_msgs/ClearFaults",
            &fields(&ClearFaultsRequest {
                names: vec!["a".into()],
            }),
            &fields(&ClearFaultsResponse {
                cleared: vec!["a".into()],
                ..Default::default()
            }),
        );
        assert!(clear.is_empty(), "{}", clear.join("\n"));
    }

    #[test]
    fn a_mismatch_is_reported() {
        #[derive(serde::Serialize)]
        struct Float64 {
            value: f32,
        }
        let (_, fields) = record(&Float64 { value: 1.0 }).unwrap();
        let p = compare("std_msgs/Float64", &fields);
        assert_eq!(p.len(), 2, "{p:?}");
        assert!(p[0].contains("`data`") && p[0].contains("`value`"));
        assert!(p[1].contains("float64 vs float32"));
    }

    #[test]
    fn mesh_state_constants_match_the_definition() {
        let def = msgdef::lookup("gearbox_msgs/MeshStates").unwrap();
        let get = |n: &str| {
            def.constants
                .iter()
                .find(|c| c.name == n)
                .unwrap()
                .value
                .parse::<u8>()
                .unwrap()
        };
        assert_eq!(get("SEPARATED"), MeshStates::SEPARATED);
        assert_eq!(get("DRIVE"), MeshStates::DRIVE);
        assert_eq!(get("BACK"), MeshStates::BACK);
        assert_eq!(get("WEDGED"), MeshStates::WEDGED);
    }

    #[test]
    fn cdr_layout_of_a_header_is_ros2s() {
        // stamp {sec: int32, nanosec: uint32}, frame_id: uint32 length incl. NUL, bytes, NUL.
        let bytes = to_cdr(&Header {
            stamp: Time { sec: 2, nanosec: 7 },
            frame_id: "ab".into(),
        })
        .unwrap();
        assert_eq!(bytes, [0, 1, 0, 0, 2, 0, 0, 0, 7, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]);
        // A float64 array after a 1-byte-aligned string is padded to 8 (CDR
        // alignment relative to the end of the encapsulation header).
        let t = to_cdr(&ToothForces {
            header: Header {
                stamp: Time::default(),
                frame_id: "a".into(),
            },
            sun_drive_force_n: vec![1.0],
            ..Default::default()
        })
        .unwrap();
        // header: 8 + 4 + 2 = 14 bytes; array length at 16, element at 24.
        assert_eq!(&t[4 + 16..4 + 20], &[1, 0, 0, 0]);
        assert_eq!(&t[4 + 24..4 + 32], &1.0f64.to_le_bytes());
    }

    #[test]
    fn time_from_secs_rounds_to_the_nanosecond() {
        assert_eq!(
            Time::from_secs(1.5),
            Time {
                sec: 1,
                nanosec: 500_000_000
            }
        );
        assert_eq!(Time::from_secs(0.001).as_nanos(), 1_000_000);
    }
}
