//! ROS 2 parameters: values, `--params-file` YAML (`node: ros__parameters:`,
//! the `/**` wildcard, namespaced node names, nested keys joined by `.`),
//! and `-p` overrides, with every value remembering where it came from so
//! that a bad one is reported with file, line and field. Pure: the files'
//! texts are given (taut_ros reads them).
//!
//! A node's typed parameter struct is read through a [`Reader`], which
//! declares each name as it reads it: the names a node takes are listed
//! once, where they are typed, and [`Reader::finish`] refuses the rest.

use std::cell::RefCell;
use std::collections::BTreeMap;

use crate::ParamsError;
use crate::yaml::{Document, Node, Scalar};

#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    Bool(bool),
    Integer(i64),
    Double(f64),
    String(String),
    BoolArray(Vec<bool>),
    IntegerArray(Vec<i64>),
    DoubleArray(Vec<f64>),
    StringArray(Vec<String>),
}

impl ParamValue {
    /// The value as `-p name:=VALUE` takes it (YAML, read back the same).
    pub fn to_arg(&self) -> String {
        fn list<T>(v: &[T], f: impl Fn(&T) -> String) -> String {
            format!("[{}]", v.iter().map(f).collect::<Vec<_>>().join(", "))
        }
        match self {
            Self::Bool(b) => b.to_string(),
            Self::Integer(i) => i.to_string(),
            Self::Double(d) => format!("{d:?}"),
            Self::String(s) => s.clone(),
            Self::BoolArray(v) => list(v, |b| b.to_string()),
            Self::IntegerArray(v) => list(v, |i| i.to_string()),
            Self::DoubleArray(v) => list(v, |d| format!("{d:?}")),
            Self::StringArray(v) => list(v, |s| s.clone()),
        }
    }

    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Bool(_) => "bool",
            Self::Integer(_) => "integer",
            Self::Double(_) => "double",
            Self::String(_) => "string",
            Self::BoolArray(_) => "bool array",
            Self::IntegerArray(_) => "integer array",
            Self::DoubleArray(_) => "double array",
            Self::StringArray(_) => "string array",
        }
    }
}

/// Parses a `-p name:=value` value with YAML rules (`500`, `0.5`, `true`,
/// `[1, 2]`, `text`).
pub fn parse_value(text: &str) -> Result<ParamValue, String> {
    let doc = Document::parse(text, "-p").map_err(|e| e.message)?;
    value_of(&doc.root()).map_err(|e| e.message)
}

fn value_of(node: &Node) -> Result<ParamValue, ParamsError> {
    if let Some(s) = node.scalar() {
        return Ok(match s {
            Scalar::Bool(b) => ParamValue::Bool(b),
            Scalar::Int(i) => ParamValue::Integer(i),
            Scalar::Float(f) => ParamValue::Double(f),
            Scalar::Str(s) => ParamValue::String(s.to_string()),
            Scalar::Null => return Err(node.error("a parameter needs a value")),
        });
    }
    let items = node
        .seq()
        .map_err(|_| node.error("a parameter value is a scalar or a list of scalars"))?;
    let scalars: Vec<Scalar> = items
        .iter()
        .map(|n| {
            n.scalar()
                .ok_or_else(|| n.error("list items must be scalars"))
        })
        .collect::<Result<_, _>>()?;
    let all = |f: fn(&Scalar) -> bool| scalars.iter().all(f);
    Ok(
        if all(|s| matches!(s, Scalar::Bool(_))) && !scalars.is_empty() {
            ParamValue::BoolArray(
                scalars
                    .iter()
                    .map(|s| matches!(s, Scalar::Bool(true)))
                    .collect(),
            )
        } else if all(|s| matches!(s, Scalar::Int(_))) && !scalars.is_empty() {
            ParamValue::IntegerArray(
                scalars
                    .iter()
                    .map(|s| if let Scalar::Int(i) = s { *i } else { 0 })
                    .collect(),
            )
        } else if all(|s| matches!(s, Scalar::Int(_) | Scalar::Float(_))) {
            ParamValue::DoubleArray(
                scalars
                    .iter()
                    .map(|s| match s {
                        Scalar::Int(i) => *i as f64,
                        Scalar::Float(f) => *f,
                        _ => 0.0,
                    })
                    .collect(),
            )
        } else if all(|s| matches!(s, Scalar::Str(_))) {
            ParamValue::StringArray(
                scalars
                    .iter()
                    .map(|s| {
                        if let Scalar::Str(t) = s {
                            t.to_string()
                        } else {
                            String::new()
                        }
                    })
                    .collect(),
            )
        } else {
            return Err(node.error("list items must all have one type"));
        },
    )
}

/// Where a value came from, for messages.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    File {
        file: String,
        line: usize,
        column: usize,
    },
    CommandLine,
    /// Set while running (ROS 2 set_parameters).
    Service,
    Default,
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Self::File { file, line, column } => write!(f, "{file}:{line}:{column}"),
            Self::CommandLine => write!(f, "--ros-args -p"),
            Self::Service => write!(f, "set_parameters"),
            Self::Default => write!(f, "default"),
        }
    }
}

/// The parameters of one node. Reading one with a default records the
/// default, so that the node's parameter services show every effective value.
#[derive(Debug, Clone, Default)]
pub struct Parameters {
    values: RefCell<BTreeMap<String, (ParamValue, Source)>>,
}

/// Does a params-file node key (`/**`, `/ns/node`, `node`, `/**/node`) select
/// the node `fqn` (`/ns/node`)?
fn selects(key: &str, fqn: &str, name: &str) -> bool {
    match key {
        "/**" | "**" => true,
        k if k == fqn || k == name || k.trim_start_matches('/') == fqn.trim_start_matches('/') => {
            true
        }
        k => k.strip_prefix("/**/").is_some_and(|n| n == name),
    }
}

impl Parameters {
    /// Loads the parameters of node `fqn` (e.g. `/base_2`) from params-file
    /// texts (in order; later files win) and `-p` overrides.
    pub fn load(
        files: &[(String, String)],
        overrides: &[(String, ParamValue)],
        fqn: &str,
    ) -> Result<Self, ParamsError> {
        let name = fqn.rsplit('/').next().unwrap_or(fqn);
        let mut p = Self::default();
        for (origin, text) in files {
            let doc = Document::parse(text, origin)?;
            let root = doc.root().map()?;
            // Wildcard sections first, so that a node's own section wins.
            let mut sections = root.items()?;
            sections.sort_by_key(|(k, _)| !k.contains("**"));
            for (key, node) in sections {
                let m = node.map()?;
                let params = m.req("ros__parameters")?;
                for (k, _) in m.items()? {
                    if k != "ros__parameters" {
                        return Err(m
                            .req(&k)?
                            .error(format!("unknown key `{k}` next to `ros__parameters`")));
                    }
                }
                if selects(&key, fqn, name) {
                    p.insert_tree(&params, "")?;
                }
            }
        }
        for (k, v) in overrides {
            p.values
                .get_mut()
                .insert(k.clone(), (v.clone(), Source::CommandLine));
        }
        Ok(p)
    }

    fn insert_tree(&mut self, node: &Node, prefix: &str) -> Result<(), ParamsError> {
        for (k, child) in node.map()?.items()? {
            let name = if prefix.is_empty() {
                k
            } else {
                format!("{prefix}.{k}")
            };
            if child.is_map() {
                self.insert_tree(&child, &name)?;
            } else {
                let value = value_of(&child)?;
                let e = child.error("");
                self.values.get_mut().insert(
                    name,
                    (
                        value,
                        Source::File {
                            file: e.file,
                            line: e.line,
                            column: e.column,
                        },
                    ),
                );
            }
        }
        Ok(())
    }

    fn set_default(&self, name: &str, value: ParamValue) {
        self.values
            .borrow_mut()
            .entry(name.to_string())
            .or_insert((value, Source::Default));
    }

    /// Sets `name` while the node runs (a set_parameters request); the
    /// node re-reads its struct from the result to check it.
    pub fn set(&mut self, name: &str, value: ParamValue) {
        self.values
            .get_mut()
            .insert(name.to_string(), (value, Source::Service));
    }

    pub fn get(&self, name: &str) -> Option<(ParamValue, Source)> {
        self.values.borrow().get(name).cloned()
    }

    /// Every parameter with its effective value (given, or default once read).
    pub fn all(&self) -> Vec<(String, ParamValue)> {
        self.values
            .borrow()
            .iter()
            .map(|(k, (v, _))| (k.clone(), v.clone()))
            .collect()
    }

    /// A located error for parameter `name`: its file:line:column (or
    /// `--ros-args -p`), the name and the message.
    pub fn error(&self, name: &str, message: String) -> ParamsError {
        let (file, line, column) = match self.values.borrow().get(name).map(|v| v.1.clone()) {
            Some(Source::File { file, line, column }) => (file, line, column),
            Some(Source::CommandLine) => ("--ros-args -p".to_string(), 0, 0),
            Some(Source::Service) => ("set_parameters".to_string(), 0, 0),
            _ => ("<parameters>".to_string(), 0, 0),
        };
        ParamsError {
            file,
            line,
            column,
            field: name.to_string(),
            message,
        }
    }

    pub fn f64_or(&self, name: &str, default: f64) -> Result<f64, ParamsError> {
        match self.get(name) {
            None => {
                self.set_default(name, ParamValue::Double(default));
                Ok(default)
            }
            Some((ParamValue::Double(v), _)) if v.is_finite() => Ok(v),
            Some((ParamValue::Integer(v), _)) => Ok(v as f64),
            Some((v, _)) => Err(self.error(
                name,
                format!("expected a finite number, found {} {v:?}", v.type_name()),
            )),
        }
    }

    pub fn positive_f64_or(&self, name: &str, default: f64) -> Result<f64, ParamsError> {
        let v = self.f64_or(name, default)?;
        if v <= 0.0 {
            return Err(self.error(name, format!("must be positive (got {v})")));
        }
        Ok(v)
    }

    pub fn non_negative_f64_or(&self, name: &str, default: f64) -> Result<f64, ParamsError> {
        let v = self.f64_or(name, default)?;
        if v < 0.0 {
            return Err(self.error(name, format!("must not be negative (got {v})")));
        }
        Ok(v)
    }

    pub fn i64_or(&self, name: &str, default: i64) -> Result<i64, ParamsError> {
        match self.get(name) {
            None => {
                self.set_default(name, ParamValue::Integer(default));
                Ok(default)
            }
            Some((ParamValue::Integer(v), _)) => Ok(v),
            Some((v, _)) => Err(self.error(
                name,
                format!("expected an integer, found {} {v:?}", v.type_name()),
            )),
        }
    }

    pub fn bool_or(&self, name: &str, default: bool) -> Result<bool, ParamsError> {
        match self.get(name) {
            None => {
                self.set_default(name, ParamValue::Bool(default));
                Ok(default)
            }
            Some((ParamValue::Bool(v), _)) => Ok(v),
            Some((v, _)) => Err(self.error(
                name,
                format!("expected true or false, found {} {v:?}", v.type_name()),
            )),
        }
    }

    pub fn string_or(&self, name: &str, default: &str) -> Result<String, ParamsError> {
        match self.get(name) {
            None => {
                self.set_default(name, ParamValue::String(default.to_string()));
                Ok(default.to_string())
            }
            Some((ParamValue::String(v), _)) => Ok(v),
            Some((v, _)) => Err(self.error(
                name,
                format!("expected a string, found {} {v:?}", v.type_name()),
            )),
        }
    }

    pub fn f64_array_or(&self, name: &str, default: &[f64]) -> Result<Vec<f64>, ParamsError> {
        match self.get(name) {
            None => {
                self.set_default(name, ParamValue::DoubleArray(default.to_vec()));
                Ok(default.to_vec())
            }
            Some((ParamValue::DoubleArray(v), _)) if v.iter().all(|x| x.is_finite()) => Ok(v),
            Some((ParamValue::IntegerArray(v), _)) => Ok(v.iter().map(|&x| x as f64).collect()),
            Some((v, _)) => Err(self.error(
                name,
                format!(
                    "expected a list of finite numbers, found {} {v:?}",
                    v.type_name()
                ),
            )),
        }
    }
}

/// Reads a node's typed parameters, declaring every name it reads: the
/// node's parameter list is what its `from_params` reads, once, with the
/// type, default and range in the same line. Every error is located at the
/// value's file:line:column (or `--ros-args -p`) with the field's name.
pub struct Reader<'a> {
    params: &'a Parameters,
    declared: RefCell<Vec<String>>,
    /// Families of names (`base_paths.`) taken whole.
    prefixes: RefCell<Vec<String>>,
}

impl<'a> Reader<'a> {
    pub fn new(params: &'a Parameters) -> Self {
        Self {
            params,
            declared: RefCell::new(Vec::new()),
            prefixes: RefCell::new(Vec::new()),
        }
    }

    fn declare(&self, name: &str) {
        self.declared.borrow_mut().push(name.to_string());
    }

    /// A located error for `name` (cross-field checks use it too).
    pub fn error(&self, name: &str, message: impl Into<String>) -> ParamsError {
        self.params.error(name, message.into())
    }

    pub fn f64(&self, name: &str, default: f64) -> Result<f64, ParamsError> {
        self.declare(name);
        self.params.f64_or(name, default)
    }

    /// A number in [min, max].
    pub fn f64_in(&self, name: &str, default: f64, min: f64, max: f64) -> Result<f64, ParamsError> {
        let v = self.f64(name, default)?;
        if !(min..=max).contains(&v) {
            return Err(self.error(name, format!("must be in [{min}, {max}] (got {v})")));
        }
        Ok(v)
    }

    /// A duration given in seconds, in [min, max] [s].
    pub fn span_in(
        &self,
        name: &str,
        default: f64,
        min: f64,
        max: f64,
    ) -> Result<crate::time::Span, ParamsError> {
        self.f64_in(name, default, min, max)
            .map(crate::time::Span::from_secs)
    }

    pub fn positive(&self, name: &str, default: f64) -> Result<f64, ParamsError> {
        self.declare(name);
        self.params.positive_f64_or(name, default)
    }

    pub fn non_negative(&self, name: &str, default: f64) -> Result<f64, ParamsError> {
        self.declare(name);
        self.params.non_negative_f64_or(name, default)
    }

    pub fn i64(&self, name: &str, default: i64) -> Result<i64, ParamsError> {
        self.declare(name);
        self.params.i64_or(name, default)
    }

    pub fn i64_in(&self, name: &str, default: i64, min: i64, max: i64) -> Result<i64, ParamsError> {
        let v = self.i64(name, default)?;
        if !(min..=max).contains(&v) {
            return Err(self.error(name, format!("must be in [{min}, {max}] (got {v})")));
        }
        Ok(v)
    }

    pub fn bool(&self, name: &str, default: bool) -> Result<bool, ParamsError> {
        self.declare(name);
        self.params.bool_or(name, default)
    }

    pub fn string(&self, name: &str, default: &str) -> Result<String, ParamsError> {
        self.declare(name);
        self.params.string_or(name, default)
    }

    /// One of `options` by its name; `default` is an option's name.
    pub fn choice<T: Copy>(
        &self,
        name: &str,
        default: &str,
        options: &[(&str, T)],
    ) -> Result<T, ParamsError> {
        let v = self.string(name, default)?;
        options
            .iter()
            .find(|(n, _)| *n == v)
            .map(|(_, t)| *t)
            .ok_or_else(|| {
                let names: Vec<&str> = options.iter().map(|(n, _)| *n).collect();
                self.error(name, format!("`{v}` is not one of {}", names.join(", ")))
            })
    }

    /// Exactly N finite numbers.
    pub fn array<const N: usize>(
        &self,
        name: &str,
        default: [f64; N],
    ) -> Result<[f64; N], ParamsError> {
        let v = self.list(name, &default)?;
        v.as_slice().try_into().map_err(|_| {
            self.error(
                name,
                format!("expected {N} numbers, got {} ({v:?})", v.len()),
            )
        })
    }

    /// A list of finite numbers of any length.
    pub fn list(&self, name: &str, default: &[f64]) -> Result<Vec<f64>, ParamsError> {
        self.declare(name);
        self.params.f64_array_or(name, default)
    }

    /// A list of integers (whole numbers written as `2.0` count too).
    pub fn integers(&self, name: &str, default: &[i64]) -> Result<Vec<i64>, ParamsError> {
        self.declare(name);
        match self.params.get(name) {
            None => {
                self.params
                    .set_default(name, ParamValue::IntegerArray(default.to_vec()));
                Ok(default.to_vec())
            }
            Some((ParamValue::IntegerArray(v), _)) => Ok(v),
            Some((ParamValue::DoubleArray(v), _))
                if v.iter()
                    .all(|x| x.fract() == 0.0 && x.abs() < 2f64.powi(53)) =>
            {
                Ok(v.iter().map(|&x| x as i64).collect())
            }
            Some((v, _)) => Err(self.error(
                name,
                format!("expected a list of integers, found {} {v:?}", v.type_name()),
            )),
        }
    }

    /// Every given parameter whose name starts with `prefix`, with its value
    /// (the family is declared whole: `base_paths.base_1`, ...).
    pub fn family(&self, prefix: &str) -> Vec<(String, ParamValue)> {
        self.prefixes.borrow_mut().push(prefix.to_string());
        self.params
            .all()
            .into_iter()
            .filter(|(k, _)| k.starts_with(prefix))
            .collect()
    }

    /// Refuses every given parameter that was not read (usually a typo),
    /// naming the ones the node takes.
    pub fn finish(self) -> Result<(), ParamsError> {
        let declared = self.declared.borrow();
        let prefixes = self.prefixes.borrow();
        for name in self.params.values.borrow().keys() {
            let known = declared.iter().any(|d| d == name)
                || prefixes.iter().any(|p| name.starts_with(p.as_str()))
                || name == "use_sim_time"
                || name == "managed";
            if !known {
                let mut list: Vec<String> = declared.clone();
                list.extend(prefixes.iter().map(|p| format!("{p}*")));
                return Err(self.params.error(
                    name,
                    format!("unknown parameter (this node takes: {})", list.join(", ")),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = "\
/**:
  ros__parameters:
    rate: 500
    robot: params/robots/mcdpr_4base_8cable.yaml
base_2:
  ros__parameters:
    rate: 1000
    limits:
      max_speed: 0.2
    names: [c3, c4]
/other:
  ros__parameters:
    rate: 7
";

    #[test]
    fn wildcard_then_own_section_then_overrides() {
        let files = vec![("base.yaml".to_string(), FILE.to_string())];
        let p = Parameters::load(&files, &[], "/base_2").unwrap();
        assert_eq!(p.i64_or("rate", 0).unwrap(), 1000);
        assert_eq!(p.f64_or("limits.max_speed", 0.0).unwrap(), 0.2);
        assert_eq!(
            p.string_or("robot", "").unwrap(),
            "params/robots/mcdpr_4base_8cable.yaml"
        );
        assert_eq!(
            p.get("names").unwrap().0,
            ParamValue::StringArray(vec!["c3".into(), "c4".into()])
        );
        let p = Parameters::load(&files, &[], "/base_1").unwrap();
        assert_eq!(p.i64_or("rate", 0).unwrap(), 500);
        let p = Parameters::load(
            &files,
            &[("rate".into(), ParamValue::Integer(250))],
            "/base_2",
        )
        .unwrap();
        assert_eq!(p.i64_or("rate", 0).unwrap(), 250);
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let files = vec![(
            "base.yaml".to_string(),
            FILE.replace("max_speed: 0.2", "max_speed: fast"),
        )];
        let p = Parameters::load(&files, &[], "/base_2").unwrap();
        let e = p.f64_or("limits.max_speed", 0.0).unwrap_err();
        assert_eq!(
            (e.file.as_str(), e.line, e.field.as_str()),
            ("base.yaml", 9, "limits.max_speed"),
            "{e}"
        );
        let r = Reader::new(&p);
        r.i64("rate", 0).unwrap();
        let e = r.finish().unwrap_err();
        assert_eq!(e.field, "limits.max_speed");
        assert!(
            e.message
                .contains("unknown parameter (this node takes: rate)"),
            "{e}"
        );
        let bad = vec![(
            "b.yaml".to_string(),
            "base_2:\n  ros_parameters:\n    rate: 1\n".to_string(),
        )];
        let e = Parameters::load(&bad, &[], "/base_2").unwrap_err();
        assert!(e.message.contains("missing field `ros__parameters`"), "{e}");
        assert_eq!(e.line, 2);
    }

    #[test]
    fn command_line_values() {
        assert_eq!(parse_value("500").unwrap(), ParamValue::Integer(500));
        assert_eq!(parse_value("0.5").unwrap(), ParamValue::Double(0.5));
        assert_eq!(parse_value("true").unwrap(), ParamValue::Bool(true));
        assert_eq!(
            parse_value("[1, 2.5]").unwrap(),
            ParamValue::DoubleArray(vec![1.0, 2.5])
        );
        assert_eq!(
            parse_value("circle").unwrap(),
            ParamValue::String("circle".into())
        );
    }
}
