//! rosbag2's `metadata.yaml` (version 9, as Jazzy writes it) and the QoS
//! profile text of `offered_qos_profiles`, both ways. Older versions are read
//! too: their QoS profiles are a YAML string with integer enums.

use std::fmt::Write as _;

use taut_core::qos::TopicQos;
use taut_core::yaml::{Document, Node};

use crate::BagError;

pub const METADATA_FILE: &str = "metadata.yaml";
pub const ROS_DISTRO: &str = "jazzy";

/// rmw's infinite duration (i64::MAX ns) as rosbag2 writes it.
const INFINITE_SEC: i64 = 9_223_372_036;
const INFINITE_NSEC: i64 = 854_775_807;

#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    pub name: String,
    pub type_name: String,
    pub serialization_format: String,
    pub qos: Vec<TopicQos>,
    pub type_hash: String,
    pub message_count: u64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FileInfo {
    pub path: String,
    pub start_ns: i64,
    pub duration_ns: i64,
    pub message_count: u64,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct BagMetadata {
    pub version: u32,
    pub storage_identifier: String,
    pub start_ns: i64,
    pub duration_ns: i64,
    pub message_count: u64,
    pub topics: Vec<TopicInfo>,
    pub files: Vec<FileInfo>,
    pub ros_distro: String,
}

fn yaml_str(s: &str) -> String {
    // Double-quoted YAML scalars: JSON's escaping is a subset that YAML reads.
    serde_json::to_string(s).expect("strings always serialize")
}

fn duration_yaml(out: &mut String, indent: &str, key: &str, ns: Option<i64>) {
    let (sec, nsec) = match ns {
        Some(ns) => (ns.div_euclid(1_000_000_000), ns.rem_euclid(1_000_000_000)),
        None => (INFINITE_SEC, INFINITE_NSEC),
    };
    let _ = writeln!(
        out,
        "{indent}{key}:\n{indent}  sec: {sec}\n{indent}  nsec: {nsec}"
    );
}

/// One profile per list item, with `indent` before every line: the text
/// rosbag2 puts in metadata.yaml (v9) and, at indent "", in the mcap
/// channel metadata `offered_qos_profiles`.
pub fn qos_profiles_yaml(profiles: &[TopicQos], indent: &str) -> String {
    if profiles.is_empty() {
        return format!("{indent}[]\n");
    }
    let mut out = String::new();
    for q in profiles {
        let inner = format!("{indent}  ");
        let (history, depth) = match q.depth {
            Some(d) => ("keep_last", d),
            None => ("keep_all", 0),
        };
        let _ = writeln!(out, "{indent}- history: {history}");
        let _ = writeln!(out, "{inner}depth: {depth}");
        let reliability = if q.reliable {
            "reliable"
        } else {
            "best_effort"
        };
        let _ = writeln!(out, "{inner}reliability: {reliability}");
        let durability = if q.transient_local {
            "transient_local"
        } else {
            "volatile"
        };
        let _ = writeln!(out, "{inner}durability: {durability}");
        duration_yaml(&mut out, &inner, "deadline", q.deadline_ns);
        duration_yaml(&mut out, &inner, "lifespan", q.lifespan_ns);
        let liveliness = if q.liveliness_manual {
            "manual_by_topic"
        } else {
            "automatic"
        };
        let _ = writeln!(out, "{inner}liveliness: {liveliness}");
        duration_yaml(&mut out, &inner, "liveliness_lease_duration", q.lease_ns);
        let _ = writeln!(out, "{inner}avoid_ros_namespace_conventions: false");
    }
    out
}

/// Reads a duration {sec, nsec}; rmw's and DDS's infinities and rosbag2's
/// "0, 0 = default" all mean unspecified.
fn duration(node: &Node) -> Result<Option<i64>, BagError> {
    let m = node.map()?;
    let sec = m.req("sec")?.i64()?;
    let nsec = m.req("nsec")?.i64()?;
    m.finish()?;
    let infinite = (sec == INFINITE_SEC && nsec == INFINITE_NSEC)
        || (sec == i32::MAX as i64 && nsec == u32::MAX as i64)
        || (sec == 0 && nsec == 0);
    Ok((!infinite).then_some(sec * 1_000_000_000 + nsec))
}

/// An enum given as text (v9) or as rmw's integer (older bags).
fn enum_value<'a>(node: &Node, names: &[(&'a str, i64)]) -> Result<&'a str, BagError> {
    use taut_core::yaml::Scalar;
    let found = match node.scalar() {
        Some(Scalar::Str(s)) => names.iter().find(|(n, _)| *n == s),
        Some(Scalar::Int(i)) => names.iter().find(|(_, v)| *v == i),
        _ => None,
    };
    let expected: Vec<&str> = names.iter().map(|(n, _)| *n).collect();
    found.map(|(n, _)| *n).ok_or_else(|| {
        node.error(format!("expected one of {}", expected.join(", ")))
            .into()
    })
}

fn qos_profile(node: &Node) -> Result<TopicQos, BagError> {
    let m = node.map()?;
    let mut q = TopicQos::default();
    if let Some(h) = m.opt("history") {
        let history = enum_value(
            &h,
            &[
                ("system_default", 0),
                ("keep_last", 1),
                ("keep_all", 2),
                ("unknown", 3),
            ],
        )?;
        let depth = m.opt("depth").map(|d| d.u32()).transpose()?.unwrap_or(10);
        q.depth = if history == "keep_all" {
            None
        } else {
            Some(depth.max(1))
        };
    }
    if let Some(r) = m.opt("reliability") {
        q.reliable = enum_value(
            &r,
            &[
                ("system_default", 0),
                ("reliable", 1),
                ("best_effort", 2),
                ("unknown", 3),
                ("best_available", 4),
            ],
        )? != "best_effort";
    }
    if let Some(d) = m.opt("durability") {
        q.transient_local = enum_value(
            &d,
            &[
                ("system_default", 0),
                ("transient_local", 1),
                ("volatile", 2),
                ("unknown", 3),
                ("best_available", 4),
            ],
        )? == "transient_local";
    }
    if let Some(d) = m.opt("deadline") {
        q.deadline_ns = duration(&d)?;
    }
    if let Some(d) = m.opt("lifespan") {
        q.lifespan_ns = duration(&d)?;
    }
    if let Some(l) = m.opt("liveliness") {
        let kind = enum_value(
            &l,
            &[
                ("system_default", 0),
                ("automatic", 1),
                ("manual_by_node", 2),
                ("manual_by_topic", 3),
                ("unknown", 4),
                ("best_available", 5),
            ],
        )?;
        q.liveliness_manual = kind.starts_with("manual");
    }
    if let Some(d) = m.opt("liveliness_lease_duration") {
        q.lease_ns = duration(&d)?;
    }
    let _ = m.opt("avoid_ros_namespace_conventions");
    m.finish()?;
    Ok(q)
}

fn qos_list(node: &Node) -> Result<Vec<TopicQos>, BagError> {
    node.seq()?.iter().map(qos_profile).collect()
}

/// `offered_qos_profiles` as found in a channel's metadata or in an old
/// metadata.yaml: YAML text holding a list of profiles (may be empty).
pub fn parse_qos_profiles(text: &str, origin: &str) -> Result<Vec<TopicQos>, BagError> {
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    let doc = Document::parse(text, origin)?;
    qos_list(&doc.root())
}

/// A `--qos-profile-overrides-path` file as `ros2 bag` reads it: a map
/// from topic name to one profile (history, depth, reliability,
/// durability, deadline, lifespan, liveliness, ...). Errors name the file,
/// line and field.
pub fn parse_qos_overrides(
    text: &str,
    origin: &str,
) -> Result<std::collections::BTreeMap<String, TopicQos>, BagError> {
    if text.trim().is_empty() {
        return Ok(Default::default());
    }
    let doc = Document::parse(text, origin)?;
    let root = doc.root();
    root.map()?
        .items()?
        .into_iter()
        .map(|(topic, node)| {
            if !topic.starts_with('/') {
                return Err(node
                    .error(format!("topic `{topic}`: expected an absolute name (/...)"))
                    .into());
            }
            Ok((topic, qos_profile(&node)?))
        })
        .collect()
}

impl BagMetadata {
    pub fn to_yaml(&self) -> String {
        let mut out = String::from("rosbag2_bagfile_information:\n");
        let w = &mut out;
        let _ = writeln!(w, "  version: {}", self.version);
        let _ = writeln!(w, "  storage_identifier: {}", self.storage_identifier);
        let _ = writeln!(w, "  duration:\n    nanoseconds: {}", self.duration_ns);
        let _ = writeln!(
            w,
            "  starting_time:\n    nanoseconds_since_epoch: {}",
            self.start_ns
        );
        let _ = writeln!(w, "  message_count: {}", self.message_count);
        if self.topics.is_empty() {
            let _ = writeln!(w, "  topics_with_message_count: []");
        } else {
            let _ = writeln!(w, "  topics_with_message_count:");
        }
        for t in &self.topics {
            let _ = writeln!(w, "    - topic_metadata:");
            let _ = writeln!(w, "        name: {}", yaml_str(&t.name));
            let _ = writeln!(w, "        type: {}", yaml_str(&t.type_name));
            let _ = writeln!(
                w,
                "        serialization_format: {}",
                yaml_str(&t.serialization_format)
            );
            if t.qos.is_empty() {
                let _ = writeln!(w, "        offered_qos_profiles: []");
            } else {
                let _ = writeln!(w, "        offered_qos_profiles:");
                w.push_str(&qos_profiles_yaml(&t.qos, "          "));
            }
            let _ = writeln!(
                w,
                "        type_description_hash: {}",
                yaml_str(&t.type_hash)
            );
            let _ = writeln!(w, "      message_count: {}", t.message_count);
        }
        let _ = writeln!(w, "  compression_format: \"\"");
        let _ = writeln!(w, "  compression_mode: \"\"");
        if self.files.is_empty() {
            let _ = writeln!(w, "  relative_file_paths: []\n  files: []");
        } else {
            let _ = writeln!(w, "  relative_file_paths:");
            for f in &self.files {
                let _ = writeln!(w, "    - {}", yaml_str(&f.path));
            }
            let _ = writeln!(w, "  files:");
        }
        for f in &self.files {
            let _ = writeln!(w, "    - path: {}", yaml_str(&f.path));
            let _ = writeln!(
                w,
                "      starting_time:\n        nanoseconds_since_epoch: {}",
                f.start_ns
            );
            let _ = writeln!(w, "      duration:\n        nanoseconds: {}", f.duration_ns);
            let _ = writeln!(w, "      message_count: {}", f.message_count);
        }
        let _ = writeln!(w, "  custom_data: ~");
        let _ = writeln!(w, "  ros_distro: {}", self.ros_distro);
        out
    }

    /// The mcap `rosbag2` record's `serialized_metadata`: the same
    /// document without the `rosbag2_bagfile_information` wrapper.
    pub fn to_record_yaml(&self) -> String {
        let text = self.to_yaml();
        let mut out = String::with_capacity(text.len());
        for line in text.lines().skip(1) {
            out.push_str(line.strip_prefix("  ").unwrap_or(line));
            out.push('\n');
        }
        out
    }

    /// Parses a metadata.yaml of any version rosbag2 has written (4 to 9).
    pub fn parse(text: &str, origin: &str) -> Result<Self, BagError> {
        let doc = Document::parse(text, origin)?;
        let root = doc.root().map()?;
        let info = root.req("rosbag2_bagfile_information")?.map()?;
        let ns = |node: Node, key: &str| -> Result<i64, BagError> {
            let m = node.map()?;
            let v = m.req(key)?.i64()?;
            Ok(v)
        };
        let mut topics = Vec::new();
        if let Some(list) = info.opt("topics_with_message_count") {
            for item in list.seq()? {
                let im = item.map()?;
                let tm = im.req("topic_metadata")?.map()?;
                let qos = match tm.opt("offered_qos_profiles") {
                    None => Vec::new(),
                    Some(n) => match n.scalar() {
                        Some(taut_core::yaml::Scalar::Str(s)) => parse_qos_profiles(s, origin)?,
                        Some(taut_core::yaml::Scalar::Null) => Vec::new(),
                        _ => qos_list(&n)?,
                    },
                };
                topics.push(TopicInfo {
                    name: tm.req("name")?.str()?.to_string(),
                    type_name: tm.req("type")?.str()?.to_string(),
                    serialization_format: tm
                        .opt("serialization_format")
                        .map(|n| n.str().map(str::to_string))
                        .transpose()?
                        .unwrap_or_else(|| "cdr".into()),
                    qos,
                    type_hash: tm
                        .opt("type_description_hash")
                        .map(|n| n.str().map(str::to_string))
                        .transpose()?
                        .unwrap_or_default(),
                    message_count: im.req("message_count")?.i64()?.max(0) as u64,
                });
            }
        }
        let mut files = Vec::new();
        if let Some(list) = info.opt("files") {
            for item in list.seq()? {
                let fm = item.map()?;
                files.push(FileInfo {
                    path: fm.req("path")?.str()?.to_string(),
                    start_ns: ns(fm.req("starting_time")?, "nanoseconds_since_epoch")?,
                    duration_ns: ns(fm.req("duration")?, "nanoseconds")?,
                    message_count: fm.req("message_count")?.i64()?.max(0) as u64,
                });
            }
        } else if let Some(list) = info.opt("relative_file_paths") {
            for item in list.seq()? {
                files.push(FileInfo {
                    path: item.str()?.to_string(),
                    start_ns: 0,
                    duration_ns: 0,
                    message_count: 0,
                });
            }
        }
        Ok(Self {
            version: info.req("version")?.u32()?,
            storage_identifier: info.req("storage_identifier")?.str()?.to_string(),
            start_ns: ns(info.req("starting_time")?, "nanoseconds_since_epoch")?,
            duration_ns: ns(info.req("duration")?, "nanoseconds")?,
            message_count: info.req("message_count")?.i64()?.max(0) as u64,
            topics,
            files,
            ros_distro: info
                .opt("ros_distro")
                .and_then(|n| n.str().ok().map(str::to_string))
                .unwrap_or_default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> BagMetadata {
        BagMetadata {
            version: 9,
            storage_identifier: "mcap".into(),
            start_ns: 1_765_000_000_000_000_001,
            duration_ns: 2_500_000_000,
            message_count: 3,
            topics: vec![TopicInfo {
                name: "/base_1/joint_states".into(),
                type_name: "sensor_msgs/msg/JointState".into(),
                serialization_format: "cdr".into(),
                qos: vec![TopicQos {
                    reliable: false,
                    depth: Some(10),
                    deadline_ns: Some(20_000_000),
                    ..TopicQos::default()
                }],
                type_hash: "RIHS01_00ff".into(),
                message_count: 3,
            }],
            files: vec![FileInfo {
                path: "run_0.mcap".into(),
                start_ns: 1_765_000_000_000_000_001,
                duration_ns: 2_500_000_000,
                message_count: 3,
            }],
            ros_distro: ROS_DISTRO.into(),
        }
    }

    #[test]
    fn metadata_round_trips_through_yaml() {
        let m = sample();
        let text = m.to_yaml();
        assert_eq!(BagMetadata::parse(&text, "metadata.yaml").unwrap(), m);
    }

    #[test]
    fn old_bags_with_integer_enums_in_a_string_are_read() {
        let profiles = "- history: 3\n  depth: 0\n  reliability: 2\n  durability: 1\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n";
        let q = parse_qos_profiles(profiles, "channel").unwrap();
        assert_eq!(q.len(), 1);
        assert!(!q[0].reliable);
        assert!(q[0].transient_local);
        assert_eq!(q[0].deadline_ns, None);
    }

    #[test]
    fn qos_overrides_read_as_ros2_bag_writes_them() {
        let text = "/fast:\n  history: keep_last\n  depth: 5\n  reliability: best_effort\n  durability: volatile\n/latched:\n  reliability: reliable\n  durability: transient_local\n";
        let o = parse_qos_overrides(text, "o.yaml").unwrap();
        assert_eq!(o["/fast"].depth, Some(5));
        assert!(!o["/fast"].reliable);
        assert!(o["/latched"].transient_local && o["/latched"].reliable);
        let e = parse_qos_overrides("/a:\n  reliability: sometimes\n", "o.yaml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("o.yaml:2") && e.contains("reliability"), "{e}");
        let e = parse_qos_overrides("a:\n  depth: 1\n", "o.yaml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("o.yaml:") && e.contains("absolute"), "{e}");
    }

    #[test]
    fn a_bad_enum_names_its_line() {
        let e = parse_qos_profiles("- history: keep_last\n  reliability: sometimes\n", "ch")
            .unwrap_err()
            .to_string();
        assert!(e.contains("ch:2:") && e.contains("reliability"), "{e}");
    }
}
