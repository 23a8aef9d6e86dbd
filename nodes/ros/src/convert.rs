//! The codecs are taut_core's ([`taut_core::node::codec`]); here what only
//! a DDS node needs: its JSON summary and the robot file.

pub use taut_core::node::codec::*;

/// A node's JSON summary: `{"node": name, ...fields of summary}`.
pub fn summary(node: &str, summary: &impl serde::Serialize) -> serde_json::Value {
    let mut v = serde_json::to_value(summary).unwrap_or_default();
    if let Some(map) = v.as_object_mut() {
        map.insert("node".into(), serde_json::Value::String(node.into()));
    }
    v
}

/// Reads and parses a robot description file.
pub fn load_robot(path: &str) -> Result<taut_core::model::Robot, crate::RosError> {
    let text = std::fs::read_to_string(path).map_err(|e| crate::RosError::File {
        file: path.to_string(),
        message: e.to_string(),
    })?;
    Ok(taut_core::model::parse_robot(&text, path)?)
}
