//! A thin typed reader over saphyr's span-annotated YAML tree, so that every
//! validation error (not only syntax errors) names the file, line, column and
//! the field path, as a user fixing a params file needs.

use std::cell::RefCell;
use std::collections::HashSet;

use nalgebra::Vector3;
use saphyr::{LoadableYamlNode, MarkedYamlOwned, ScalarOwned, YamlDataOwned};

use crate::error::ParamsError;

/// A parsed YAML document plus the name it came from (a path, for messages).
pub struct Document {
    origin: String,
    root: MarkedYamlOwned,
}

impl Document {
    /// Parses `text`; `origin` is only used in messages (usually the file path).
    pub fn parse(text: &str, origin: &str) -> Result<Self, ParamsError> {
        let mut docs = MarkedYamlOwned::load_from_str(text).map_err(|e| ParamsError {
            file: origin.to_string(),
            line: e.marker().line(),
            column: e.marker().col() + 1,
            field: String::new(),
            message: format!("YAML syntax: {}", e.info()),
        })?;
        if docs.is_empty() {
            return Err(ParamsError {
                file: origin.to_string(),
                line: 1,
                column: 1,
                field: String::new(),
                message: "the file is empty".into(),
            });
        }
        Ok(Self {
            origin: origin.to_string(),
            root: docs.swap_remove(0),
        })
    }

    pub fn root(&self) -> Node<'_> {
        Node {
            origin: &self.origin,
            yaml: &self.root,
            path: String::new(),
        }
    }
}

/// One node of the document with its field path (`cables[2].pulley.radius`).
#[derive(Clone)]
pub struct Node<'a> {
    origin: &'a str,
    yaml: &'a MarkedYamlOwned,
    path: String,
}

impl<'a> Node<'a> {
    pub fn line(&self) -> usize {
        self.yaml.span.start.line()
    }

    /// An error located at this node.
    pub fn error(&self, message: impl Into<String>) -> ParamsError {
        ParamsError {
            file: self.origin.to_string(),
            line: self.yaml.span.start.line(),
            column: self.yaml.span.start.col() + 1,
            field: self.path.clone(),
            message: message.into(),
        }
    }

    fn kind(&self) -> &'static str {
        match &self.yaml.data {
            YamlDataOwned::Value(ScalarOwned::Null) => "null",
            YamlDataOwned::Value(ScalarOwned::Boolean(_)) => "a boolean",
            YamlDataOwned::Value(ScalarOwned::Integer(_)) => "an integer",
            YamlDataOwned::Value(ScalarOwned::FloatingPoint(_)) => "a number",
            YamlDataOwned::Value(ScalarOwned::String(_)) => "a string",
            YamlDataOwned::Sequence(_) => "a list",
            YamlDataOwned::Mapping(_) => "a mapping",
            _ => "an unsupported YAML node",
        }
    }

    /// The value of a scalar node, or None for lists and mappings.
    pub fn scalar(&self) -> Option<Scalar<'a>> {
        match &self.yaml.data {
            YamlDataOwned::Value(ScalarOwned::Boolean(b)) => Some(Scalar::Bool(*b)),
            YamlDataOwned::Value(ScalarOwned::Integer(i)) => Some(Scalar::Int(*i)),
            YamlDataOwned::Value(ScalarOwned::FloatingPoint(f)) => {
                Some(Scalar::Float(f.into_inner()))
            }
            YamlDataOwned::Value(ScalarOwned::String(s)) => Some(Scalar::Str(s.as_str())),
            YamlDataOwned::Value(ScalarOwned::Null) => Some(Scalar::Null),
            _ => None,
        }
    }

    pub fn is_map(&self) -> bool {
        matches!(self.yaml.data, YamlDataOwned::Mapping(_))
    }

    pub fn f64(&self) -> Result<f64, ParamsError> {
        let v = match &self.yaml.data {
            YamlDataOwned::Value(ScalarOwned::FloatingPoint(f)) => f.into_inner(),
            YamlDataOwned::Value(ScalarOwned::Integer(i)) => *i as f64,
            _ => return Err(self.error(format!("expected a number, found {}", self.kind()))),
        };
        if !v.is_finite() {
            return Err(self.error(format!("expected a finite number, found {v}")));
        }
        Ok(v)
    }

    pub fn positive_f64(&self) -> Result<f64, ParamsError> {
        let v = self.f64()?;
        if v <= 0.0 {
            return Err(self.error(format!("must be positive (got {v})")));
        }
        Ok(v)
    }

    pub fn non_negative_f64(&self) -> Result<f64, ParamsError> {
        let v = self.f64()?;
        if v < 0.0 {
            return Err(self.error(format!("must not be negative (got {v})")));
        }
        Ok(v)
    }

    pub fn u32(&self) -> Result<u32, ParamsError> {
        match &self.yaml.data {
            YamlDataOwned::Value(ScalarOwned::Integer(i)) if *i >= 0 && *i <= u32::MAX as i64 => {
                Ok(*i as u32)
            }
            _ => Err(self.error(format!(
                "expected a non-negative integer, found {}",
                self.kind()
            ))),
        }
    }

    pub fn i64(&self) -> Result<i64, ParamsError> {
        match &self.yaml.data {
            YamlDataOwned::Value(ScalarOwned::Integer(i)) => Ok(*i),
            _ => Err(self.error(format!("expected an integer, found {}", self.kind()))),
        }
    }

    pub fn bool(&self) -> Result<bool, ParamsError> {
        match &self.yaml.data {
            YamlDataOwned::Value(ScalarOwned::Boolean(b)) => Ok(*b),
            _ => Err(self.error(format!("expected true or false, found {}", self.kind()))),
        }
    }

    pub fn str(&self) -> Result<&'a str, ParamsError> {
        match &self.yaml.data {
            YamlDataOwned::Value(ScalarOwned::String(s)) => Ok(s.as_str()),
            _ => Err(self.error(format!("expected a string, found {}", self.kind()))),
        }
    }

    pub fn seq(&self) -> Result<Vec<Node<'a>>, ParamsError> {
        match &self.yaml.data {
            YamlDataOwned::Sequence(items) => Ok(items
                .iter()
                .enumerate()
                .map(|(i, y)| Node {
                    origin: self.origin,
                    yaml: y,
                    path: format!("{}[{i}]", self.path),
                })
                .collect()),
            _ => Err(self.error(format!("expected a list, found {}", self.kind()))),
        }
    }

    /// A list of exactly `N` numbers.
    pub fn f64_array<const N: usize>(&self) -> Result<[f64; N], ParamsError> {
        let items = self.seq()?;
        if items.len() != N {
            return Err(self.error(format!("expected {N} numbers, found {}", items.len())));
        }
        let mut out = [0.0; N];
        for (o, item) in out.iter_mut().zip(&items) {
            *o = item.f64()?;
        }
        Ok(out)
    }

    pub fn vector3(&self) -> Result<Vector3<f64>, ParamsError> {
        Ok(Vector3::from(self.f64_array::<3>()?))
    }

    /// A mapping whose keys must all be among `known`: checked before any
    /// field is read, so a misspelt required key is reported as unknown (with
    /// the expected names), not as missing.
    pub fn map_of(&self, known: &[&str]) -> Result<Map<'a>, ParamsError> {
        let m = self.map()?;
        for (k, _) in m.entries() {
            let name = match &k.data {
                YamlDataOwned::Value(ScalarOwned::String(s)) => s.as_str(),
                _ => "<non-string key>",
            };
            if !known.contains(&name) {
                let key_node = m.child(name, k);
                return Err(key_node.error(format!(
                    "unknown key `{name}` (expected one of: {})",
                    known.join(", ")
                )));
            }
        }
        Ok(m)
    }

    pub fn map(&self) -> Result<Map<'a>, ParamsError> {
        match &self.yaml.data {
            YamlDataOwned::Mapping(_) => Ok(Map {
                node: self.clone(),
                used: RefCell::new(HashSet::new()),
            }),
            _ => Err(self.error(format!("expected a mapping, found {}", self.kind()))),
        }
    }
}

/// A scalar YAML value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scalar<'a> {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(&'a str),
}

/// A mapping that remembers which keys were read, so that `finish` can
/// reject unknown (usually misspelt) keys.
pub struct Map<'a> {
    node: Node<'a>,
    used: RefCell<HashSet<String>>,
}

impl<'a> Map<'a> {
    pub fn node(&self) -> &Node<'a> {
        &self.node
    }

    fn entries(&self) -> impl Iterator<Item = (&'a MarkedYamlOwned, &'a MarkedYamlOwned)> {
        let map = match &self.node.yaml.data {
            YamlDataOwned::Mapping(m) => m,
            _ => unreachable!("Map is only built from mappings"),
        };
        map.iter()
    }

    fn child(&self, key: &str, yaml: &'a MarkedYamlOwned) -> Node<'a> {
        let path = if self.node.path.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.node.path)
        };
        Node {
            origin: self.node.origin,
            yaml,
            path,
        }
    }

    /// Every (key, value) in file order; non-string keys are an error.
    pub fn items(&self) -> Result<Vec<(String, Node<'a>)>, ParamsError> {
        let mut out = Vec::new();
        for (k, v) in self.entries() {
            let key = match &k.data {
                YamlDataOwned::Value(ScalarOwned::String(s)) => s.clone(),
                _ => {
                    let n = Node {
                        origin: self.node.origin,
                        yaml: k,
                        path: self.node.path.clone(),
                    };
                    return Err(n.error("keys must be strings"));
                }
            };
            self.used.borrow_mut().insert(key.clone());
            out.push((key.clone(), self.child(&key, v)));
        }
        Ok(out)
    }

    pub fn opt(&self, key: &str) -> Option<Node<'a>> {
        self.used.borrow_mut().insert(key.to_string());
        self.entries()
            .find(|(k, _)| matches!(&k.data, YamlDataOwned::Value(ScalarOwned::String(s)) if s == key))
            .map(|(_, v)| self.child(key, v))
    }

    pub fn req(&self, key: &str) -> Result<Node<'a>, ParamsError> {
        self.opt(key).ok_or_else(|| {
            let mut e = self.node.error(format!("missing field `{key}`"));
            e.field = if e.field.is_empty() {
                key.to_string()
            } else {
                format!("{}.{key}", e.field)
            };
            e
        })
    }

    /// Rejects every key that was not asked for with `opt` or `req`.
    pub fn finish(self) -> Result<(), ParamsError> {
        let used = self.used.borrow();
        let mut expected: Vec<&str> = used.iter().map(String::as_str).collect();
        expected.sort_unstable();
        for (k, _) in self.entries() {
            let name = match &k.data {
                YamlDataOwned::Value(ScalarOwned::String(s)) => s.clone(),
                _ => String::from("<non-string key>"),
            };
            if !used.contains(&name) {
                let key_node = self.child(&name, k);
                return Err(key_node.error(format!(
                    "unknown key `{name}` (expected one of: {})",
                    expected.join(", ")
                )));
            }
        }
        Ok(())
    }
}
