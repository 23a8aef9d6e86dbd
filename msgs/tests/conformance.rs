//! Every Rust message struct against its .msg / .action file: the fields'
//! names, types and order (what CDR serializes), and the definition text's
//! fields and constants. taut's own files are `msg/` and `action/`; the
//! standard ones come from ROS 2 Jazzy's interface wheels in the venv that
//! `tests/run-all` prepares (`<venv>/share/<pkg>/msg/*.msg`).
//!
//! The struct side is read by deserializing through a probe that records
//! what serde asks for: field names and order from `deserialize_struct`,
//! element types from a one-element sequence, fixed sizes from tuples.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde::de::{self, DeserializeSeed, Deserializer, SeqAccess, Visitor};
use taut_msgs::*;

/// The shape of a type as CDR sees it.
#[derive(Debug, Clone, PartialEq)]
enum Shape {
    Primitive(&'static str),
    Sequence(Box<Shape>),
    Array(usize, Box<Shape>),
    Struct(String, Vec<(String, Shape)>),
}

#[derive(Debug)]
struct ProbeError(String);

impl std::fmt::Display for ProbeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ProbeError {}

impl de::Error for ProbeError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Self(msg.to_string())
    }
}

/// Deserializes anything, recording the shape into `out`.
struct Probe<'a> {
    out: &'a mut Option<Shape>,
}

macro_rules! primitive {
    ($($method:ident => $name:literal, $visit:ident($value:expr)),* $(,)?) => {
        $(fn $method<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ProbeError> {
            *self.out = Some(Shape::Primitive($name));
            v.$visit($value)
        })*
    };
}

/// Elements for sequences (one) and tuples (n), recording the first.
struct Elements<'a> {
    left: usize,
    first: &'a mut Option<Shape>,
    scratch: Option<Shape>,
}

impl<'de> SeqAccess<'de> for Elements<'_> {
    type Error = ProbeError;
    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, ProbeError> {
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        let out = if self.first.is_none() {
            &mut *self.first
        } else {
            &mut self.scratch
        };
        seed.deserialize(Probe { out }).map(Some)
    }
}

/// A struct's fields, in order, recording each one's shape.
struct Fields<'a> {
    names: &'static [&'static str],
    next: usize,
    out: &'a mut Vec<(String, Shape)>,
}

impl<'de> SeqAccess<'de> for Fields<'_> {
    type Error = ProbeError;
    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, ProbeError> {
        let Some(name) = self.names.get(self.next) else {
            return Ok(None);
        };
        self.next += 1;
        let mut shape = None;
        let v = seed.deserialize(Probe { out: &mut shape })?;
        self.out.push((
            name.to_string(),
            shape.ok_or_else(|| ProbeError(name.to_string()))?,
        ));
        Ok(Some(v))
    }
}

impl<'de> Deserializer<'de> for Probe<'_> {
    type Error = ProbeError;

    primitive!(
        deserialize_bool => "bool", visit_bool(false),
        deserialize_i8 => "int8", visit_i8(0),
        deserialize_i16 => "int16", visit_i16(0),
        deserialize_i32 => "int32", visit_i32(0),
        deserialize_i64 => "int64", visit_i64(0),
        deserialize_u8 => "uint8", visit_u8(0),
        deserialize_u16 => "uint16", visit_u16(0),
        deserialize_u32 => "uint32", visit_u32(0),
        deserialize_u64 => "uint64", visit_u64(0),
        deserialize_f32 => "float32", visit_f32(0.0),
        deserialize_f64 => "float64", visit_f64(0.0),
        deserialize_str => "string", visit_str(""),
        deserialize_string => "string", visit_string(String::new()),
    );

    fn deserialize_seq<V: Visitor<'de>>(self, v: V) -> Result<V::Value, ProbeError> {
        let mut first = None;
        let value = v.visit_seq(Elements {
            left: 1,
            first: &mut first,
            scratch: None,
        })?;
        *self.out = Some(Shape::Sequence(Box::new(
            first.ok_or_else(|| ProbeError("empty sequence".into()))?,
        )));
        Ok(value)
    }

    fn deserialize_tuple<V: Visitor<'de>>(self, len: usize, v: V) -> Result<V::Value, ProbeError> {
        let mut first = None;
        let value = v.visit_seq(Elements {
            left: len,
            first: &mut first,
            scratch: None,
        })?;
        *self.out = Some(Shape::Array(
            len,
            Box::new(first.ok_or_else(|| ProbeError("empty tuple".into()))?),
        ));
        Ok(value)
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        fields: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, ProbeError> {
        let mut out = Vec::new();
        let value = v.visit_seq(Fields {
            names: fields,
            next: 0,
            out: &mut out,
        })?;
        *self.out = Some(Shape::Struct(name.to_string(), out));
        Ok(value)
    }

    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, ProbeError> {
        Err(ProbeError("a self-describing type in a message".into()))
    }

    serde::forward_to_deserialize_any! {
        char bytes byte_buf option unit unit_struct newtype_struct
        tuple_struct map enum identifier ignored_any i128 u128
    }
}

fn shape_of<'de, T: Deserialize<'de>>() -> Vec<(String, Shape)> {
    let mut out = None;
    T::deserialize(Probe { out: &mut out }).expect("probe deserializes");
    match out {
        Some(Shape::Struct(_, fields)) => fields,
        other => panic!("not a struct: {other:?}"),
    }
}

/// A .msg file's fields (name, type) and constants (type, name, value),
/// comments and defaults dropped.
#[derive(Debug, PartialEq)]
struct Msg {
    fields: Vec<(String, String)>,
    constants: Vec<(String, String, String)>,
}

fn parse_msg(text: &str) -> Msg {
    let mut m = Msg {
        fields: Vec::new(),
        constants: Vec::new(),
    };
    for line in text.lines() {
        let line = line.split('#').next().unwrap().trim();
        if line.is_empty() {
            continue;
        }
        let (ty, rest) = line.split_once(char::is_whitespace).expect("type name");
        let rest = rest.trim();
        if let Some((name, value)) = rest.split_once('=') {
            m.constants
                .push((ty.into(), name.trim().into(), value.trim().into()));
        } else {
            let name = rest.split_whitespace().next().unwrap();
            m.fields.push((name.into(), ty.into()));
        }
    }
    m
}

/// Does the struct field's shape carry the .msg type `ty` (of package `pkg`)?
fn matches(ty: &str, shape: &Shape) -> bool {
    if let Some(inner) = ty.strip_suffix("[]") {
        return matches!(shape, Shape::Sequence(s) if matches(inner, s));
    }
    if let Some((inner, n)) = ty.strip_suffix(']').and_then(|t| t.split_once('[')) {
        let n: usize = n.parse().expect("array size");
        return matches!(shape, Shape::Array(m, s) if *m == n && matches(inner, s));
    }
    let ty = match ty {
        "byte" => "uint8",
        "char" => "uint8",
        other => other,
    };
    match shape {
        Shape::Primitive(p) => *p == ty,
        // The struct's name is the type's (case aside: TFMessage).
        Shape::Struct(name, _) => ty
            .rsplit('/')
            .next()
            .is_some_and(|t| t.eq_ignore_ascii_case(name)),
        _ => false,
    }
}

fn check_fields(what: &str, msg: &Msg, shape: &[(String, Shape)]) -> Vec<String> {
    let mut errors = Vec::new();
    if msg.fields.len() != shape.len() {
        errors.push(format!(
            "{what}: the file has {} fields, the struct {}",
            msg.fields.len(),
            shape.len()
        ));
    }
    for ((name, ty), (field, s)) in msg.fields.iter().zip(shape) {
        if name != field || !matches(ty, s) {
            errors.push(format!(
                "{what}: file `{ty} {name}`, struct `{field}: {s:?}`"
            ));
        }
    }
    errors
}

/// Where the standard .msg files are: TAUT_ROS_SHARE, else the venv of
/// tests/run-all.
fn ros_share() -> Option<PathBuf> {
    let dir = std::env::var_os("TAUT_ROS_SHARE")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/share"));
    dir.join("std_msgs/msg/Header.msg").exists().then_some(dir)
}

/// [`ros_share`], or None with SKIPPED said (a failure with
/// TAUT_REQUIRE_ALL=1).
fn ros_share_or_skip() -> Option<PathBuf> {
    let share = ros_share();
    if share.is_none() {
        let why = "no ROS 2 Jazzy interface files (run tests/run-all, or set TAUT_ROS_SHARE)";
        assert!(
            std::env::var("TAUT_REQUIRE_ALL").as_deref() != Ok("1"),
            "{why}"
        );
        eprintln!("SKIPPED: {why}");
    }
    share
}

fn own_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

/// One message type against its file; the definition text too.
fn check<'de, M: RosMessage + Deserialize<'de>>(file: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let msg = parse_msg(&text);
    let mut errors = check_fields(&M::ros_name(), &msg, &shape_of::<M>());
    let own = parse_msg(M::FIELDS);
    if own != msg {
        errors.push(format!(
            "{}: the definition text differs from {}: {own:?} vs {msg:?}",
            M::ros_name(),
            file.display()
        ));
    }
    errors
}

#[test]
fn own_messages_and_actions_match_their_files() {
    let dir = own_dir();
    let mut errors = Vec::new();
    errors.extend(check::<CableCommand>(&dir.join("msg/CableCommand.msg")));
    errors.extend(check::<CalibrationResult>(
        &dir.join("msg/CalibrationResult.msg"),
    ));
    macro_rules! action {
        ($($a:ident),*) => {$({
            let file = dir.join(format!("action/{}.action", <$a as RosAction>::NAME));
            let text = std::fs::read_to_string(&file).unwrap();
            assert_eq!(text, <$a as RosAction>::DEFINITION);
            let parts: Vec<&str> = text.split("\n---\n").collect();
            assert_eq!(parts.len(), 3, "{}", file.display());
            let name = <$a as RosAction>::ros_name();
            errors.extend(check_fields(&format!("{name} goal"), &parse_msg(parts[0]),
                &shape_of::<<$a as RosAction>::Goal>()));
            errors.extend(check_fields(&format!("{name} result"), &parse_msg(parts[1]),
                &shape_of::<<$a as RosAction>::Result>()));
            errors.extend(check_fields(&format!("{name} feedback"), &parse_msg(parts[2]),
                &shape_of::<<$a as RosAction>::Feedback>()));
        })*};
    }
    for_all_actions!(action);
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

#[test]
fn standard_messages_match_ros2_jazzy() {
    let Some(share) = ros_share_or_skip() else {
        return;
    };
    let mut errors = Vec::new();
    let (mut checked, mut absent) = (0, Vec::new());
    macro_rules! each {
        ($($ty:ident),*) => {$(
            let package = <$ty as RosMessage>::PACKAGE;
            let file = share.join(format!("{package}/msg/{}.msg", <$ty as RosMessage>::NAME));
            if package == "taut_msgs" {
            } else if !share.join(package).exists() {
                absent.push(<$ty as RosMessage>::ros_name());
            } else {
                errors.extend(check::<$ty>(&file));
                checked += 1;
            }
        )*};
    }
    for_all_messages!(each);
    assert!(errors.is_empty(), "{}", errors.join("\n"));
    // tf2_msgs is the one package of these that PyPI has no wheel of.
    assert_eq!(absent, ["tf2_msgs/msg/TFMessage"], "{checked} checked");
    assert!(checked >= 20, "{checked}");
}

#[test]
fn the_probe_sees_what_a_wrong_struct_gets_wrong() {
    // JointState's fields with effort and velocity swapped, and a position
    // of f32: the checks must name both.
    #[derive(Deserialize)]
    #[allow(dead_code)]
    struct Wrong {
        header: Header,
        name: Vec<String>,
        position: Vec<f32>,
        effort: Vec<f64>,
        velocity: Vec<f64>,
    }
    let msg = parse_msg(JointState::FIELDS);
    let errors = check_fields("wrong", &msg, &shape_of::<Wrong>());
    assert_eq!(errors.len(), 3, "{errors:?}");
    assert!(errors[0].contains("position"), "{errors:?}");
    let right = check_fields("right", &msg, &shape_of::<JointState>());
    assert!(right.is_empty(), "{right:?}");
    // Fixed-size arrays keep their size.
    let imu = shape_of::<Imu>();
    assert!(matches("float64[9]", &imu[2].1), "{imu:?}");
    assert!(!matches("float64[8]", &imu[2].1));
}

/// The lifecycle services' request and response structs against their .srv
/// files (the fields of each half).
#[test]
fn lifecycle_services_match_ros2_jazzy() {
    let Some(share) = ros_share_or_skip() else {
        return;
    };
    fn halves(share: &Path, name: &str) -> (Msg, Msg) {
        let file = share.join(format!("lifecycle_msgs/srv/{name}.srv"));
        let text = std::fs::read_to_string(&file).unwrap();
        let (req, resp) = text.split_once("---").expect("a request and a response");
        (parse_msg(req), parse_msg(resp))
    }
    let mut errors = Vec::new();
    let (req, resp) = halves(&share, "ChangeState");
    errors.extend(check_fields(
        "ChangeState request",
        &req,
        &shape_of::<ChangeStateRequest>(),
    ));
    errors.extend(check_fields(
        "ChangeState response",
        &resp,
        &shape_of::<ChangeStateResponse>(),
    ));
    for (name, shape) in [
        ("GetState", shape_of::<GetStateResponse>()),
        (
            "GetAvailableStates",
            shape_of::<GetAvailableStatesResponse>(),
        ),
        (
            "GetAvailableTransitions",
            shape_of::<GetAvailableTransitionsResponse>(),
        ),
    ] {
        let (req, resp) = halves(&share, name);
        // rosidl's one dummy byte of an empty message.
        let mut empty = shape_of::<EmptyRequest>();
        assert_eq!(empty.remove(0).0, "structure_needs_at_least_one_member");
        errors.extend(check_fields(&format!("{name} request"), &req, &empty));
        errors.extend(check_fields(&format!("{name} response"), &resp, &shape));
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}
