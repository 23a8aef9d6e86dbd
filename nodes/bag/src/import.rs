//! `taut bag import-csv`: a CSV time series into a bag, as a mapping YAML
//! says: the time column (header stamps and log times are its values,
//! parsed digit by digit to the nanosecond), a row filter such as
//! `segment == 1`, and per topic the message type and each field's column
//! with an optional scale and offset (`relative: true` subtracts the first
//! imported row's value: what an incremental encoder reads).

use std::path::Path;

use taut_core::qos::TopicQos;
use taut_core::yaml::{Document, Node};
use taut_msgs::{Header, Imu, JointState, Quaternion, RosMessage, Time};

use crate::write::{BagWriter, TopicSpec, WriterOptions};
use crate::{BagError, BagMetadata};

#[derive(Debug, Clone)]
pub struct Column {
    pub name: String,
    pub scale: f64,
    pub offset: f64,
    pub relative: bool,
    /// Where the mapping names it, for errors.
    pub line: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

#[derive(Debug, Clone)]
pub struct RowFilter {
    pub column: String,
    pub op: Op,
    pub value: f64,
    pub line: usize,
}

#[derive(Debug, Clone)]
pub enum Fields {
    JointState {
        names: Vec<String>,
        position: Vec<Column>,
        velocity: Vec<Column>,
        effort: Vec<Column>,
    },
    /// Orientation from roll, pitch, yaw [rad], R = Rz(yaw) Ry(pitch) Rx(roll)
    /// (the convention AHRS units report).
    Imu { rpy: [Column; 3] },
}

#[derive(Debug, Clone)]
pub struct TopicMap {
    pub topic: String,
    pub frame_id: String,
    pub fields: Fields,
}

#[derive(Debug, Clone)]
pub struct Mapping {
    pub origin: String,
    pub time_column: Column,
    pub filter: Option<RowFilter>,
    pub topics: Vec<TopicMap>,
}

fn column(node: &Node) -> Result<Column, BagError> {
    if let Ok(name) = node.str() {
        return Ok(Column {
            name: name.to_string(),
            scale: 1.0,
            offset: 0.0,
            relative: false,
            line: node.line(),
        });
    }
    let m = node.map()?;
    let c = Column {
        name: m.req("column")?.str()?.to_string(),
        scale: m.opt("scale").map(|n| n.f64()).transpose()?.unwrap_or(1.0),
        offset: m.opt("offset").map(|n| n.f64()).transpose()?.unwrap_or(0.0),
        relative: m
            .opt("relative")
            .map(|n| n.bool())
            .transpose()?
            .unwrap_or(false),
        line: node.line(),
    };
    m.finish()?;
    Ok(c)
}

fn columns(node: Option<Node>, n: usize) -> Result<Vec<Column>, BagError> {
    let Some(node) = node else {
        return Ok(Vec::new());
    };
    let list = node.seq()?;
    if list.len() != n {
        return Err(node
            .error(format!(
                "{} columns for {n} joint names: give one per name",
                list.len()
            ))
            .into());
    }
    list.iter().map(column).collect()
}

fn row_filter(node: &Node) -> Result<RowFilter, BagError> {
    let text = node.str()?;
    let parts: Vec<&str> = text.split_whitespace().collect();
    let bad = || {
        node.error(format!(
            "`{text}`: expected `COLUMN OP NUMBER` with OP one of == != < <= > >="
        ))
    };
    let [col, op, value] = parts.as_slice() else {
        return Err(bad().into());
    };
    let op = match *op {
        "==" => Op::Eq,
        "!=" => Op::Ne,
        "<" => Op::Lt,
        "<=" => Op::Le,
        ">" => Op::Gt,
        ">=" => Op::Ge,
        _ => return Err(bad().into()),
    };
    Ok(RowFilter {
        column: col.to_string(),
        op,
        value: value.parse().map_err(|_| bad())?,
        line: node.line(),
    })
}

pub fn parse_mapping(text: &str, origin: &str) -> Result<Mapping, BagError> {
    let doc = Document::parse(text, origin)?;
    let root = doc.root().map_of(&["time_column", "filter", "topics"])?;
    let time_column = column(&root.req("time_column")?)?;
    let filter = root.opt("filter").map(|n| row_filter(&n)).transpose()?;
    let mut topics = Vec::new();
    for item in root.req("topics")?.seq()? {
        let m = item.map()?;
        let type_node = m.req("type")?;
        let type_name = type_node.str()?;
        let fields = if type_name == JointState::ros_name() {
            let names: Vec<String> = m
                .req("names")?
                .seq()?
                .iter()
                .map(|n| n.str().map(str::to_string))
                .collect::<Result<_, _>>()?;
            let f = Fields::JointState {
                position: columns(m.opt("position"), names.len())?,
                velocity: columns(m.opt("velocity"), names.len())?,
                effort: columns(m.opt("effort"), names.len())?,
                names,
            };
            if let Fields::JointState {
                position,
                velocity,
                effort,
                ..
            } = &f
                && position.is_empty()
                && velocity.is_empty()
                && effort.is_empty()
            {
                return Err(item
                    .error("maps no field: give position, velocity or effort")
                    .into());
            }
            f
        } else if type_name == Imu::ros_name() {
            let rpy_node = m.req("orientation_rpy")?;
            let rpy = columns(Some(rpy_node.clone()), 3)?;
            Fields::Imu {
                rpy: rpy.try_into().expect("checked: three columns"),
            }
        } else {
            return Err(type_node
                .error(format!(
                    "type `{type_name}`: import maps {} and {}",
                    JointState::ros_name(),
                    Imu::ros_name()
                ))
                .into());
        };
        topics.push(TopicMap {
            topic: m.req("topic")?.str()?.to_string(),
            frame_id: m
                .opt("frame_id")
                .map(|n| n.str().map(str::to_string))
                .transpose()?
                .unwrap_or_default(),
            fields,
        });
        m.finish()?;
    }
    if topics.is_empty() {
        return Err(root
            .node()
            .error("topics: the mapping imports no topic")
            .into());
    }
    root.finish()?;
    Ok(Mapping {
        origin: origin.to_string(),
        time_column,
        filter,
        topics,
    })
}

/// "60.1235" -> 60_123_500_000 ns, exactly (no float rounding).
pub fn decimal_to_ns(text: &str) -> Option<i64> {
    let t = text.trim();
    let (neg, t) = t.strip_prefix('-').map_or((false, t), |r| (true, r));
    let (int, frac) = t.split_once('.').unwrap_or((t, ""));
    if int.is_empty() && frac.is_empty()
        || !int.bytes().all(|b| b.is_ascii_digit())
        || !frac.bytes().all(|b| b.is_ascii_digit())
        || frac.len() > 9
    {
        return None;
    }
    let secs: i64 = if int.is_empty() { 0 } else { int.parse().ok()? };
    let mut nanos: i64 = 0;
    for (i, b) in frac.bytes().enumerate() {
        nanos += i64::from(b - b'0') * 10i64.pow(8 - i as u32);
    }
    let v = secs.checked_mul(1_000_000_000)?.checked_add(nanos)?;
    Some(if neg { -v } else { v })
}

/// Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll).
fn quaternion_zyx(roll: f64, pitch: f64, yaw: f64) -> Quaternion {
    let (sr, cr) = (roll / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sy, cy) = (yaw / 2.0).sin_cos();
    Quaternion {
        x: sr * cp * cy - cr * sp * sy,
        y: cr * sp * cy + sr * cp * sy,
        z: cr * cp * sy - sr * sp * cy,
        w: cr * cp * cy + sr * sp * sy,
    }
}

struct Resolved {
    index: usize,
    col: Column,
    first: Option<f64>,
}

impl Resolved {
    fn value(&mut self, raw: f64) -> f64 {
        let base = if self.col.relative {
            *self.first.get_or_insert(raw)
        } else {
            0.0
        };
        (raw - base) * self.col.scale + self.col.offset
    }
}

/// Imports `csv_text` into a new bag at `out`. Returns its metadata. On
/// an error nothing is left at `out`.
pub fn import_csv(
    mapping: &Mapping,
    csv_text: &str,
    csv_name: &str,
    out: &Path,
    opts: WriterOptions,
) -> Result<BagMetadata, BagError> {
    let existed = out.exists();
    let result = import_into(mapping, csv_text, csv_name, out, opts);
    if result.is_err() && !existed {
        let _ = std::fs::remove_dir_all(out);
    }
    result
}

/// A CSV error with the line it is on.
fn csv_error(csv_name: &str, e: &csv::Error) -> BagError {
    let line = e.position().map_or(0, |p| p.line());
    let what = match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("{len} fields, the header has {expected_len}"),
        csv::ErrorKind::Utf8 { err, .. } => format!("not UTF-8 text: {err}"),
        _ => e.to_string(),
    };
    BagError::Usage(format!("{csv_name}:{line}: {what}"))
}

fn import_into(
    mapping: &Mapping,
    csv_text: &str,
    csv_name: &str,
    out: &Path,
    opts: WriterOptions,
) -> Result<BagMetadata, BagError> {
    // The csv crate: quoted fields, CRLF line ends; a UTF-8 BOM (what
    // spreadsheet programs write) is not part of the first column's name.
    let text = csv_text.strip_prefix('\u{feff}').unwrap_or(csv_text);
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| csv_error(csv_name, &e))?
        .iter()
        .map(str::to_string)
        .collect();
    if header.iter().all(String::is_empty) {
        return Err(BagError::Usage(format!("{csv_name}: empty file")));
    }
    for (k, h) in header.iter().enumerate() {
        if h.is_empty() {
            return Err(BagError::Usage(format!(
                "{csv_name}:1: column {} of the header has no name",
                k + 1
            )));
        }
        if header[..k].contains(h) {
            return Err(BagError::Usage(format!(
                "{csv_name}:1: column `{h}` appears twice in the header"
            )));
        }
    }
    let find = |c: &Column| -> Result<usize, BagError> {
        header.iter().position(|h| *h == c.name).ok_or_else(|| {
            BagError::Usage(format!(
                "{}:{}: column `{}` is not in {csv_name}'s header",
                mapping.origin, c.line, c.name
            ))
        })
    };
    let resolve = |c: &Column| -> Result<Resolved, BagError> {
        Ok(Resolved {
            index: find(c)?,
            col: c.clone(),
            first: None,
        })
    };
    let time_index = find(&mapping.time_column)?;
    let filter = match &mapping.filter {
        Some(f) => Some((
            find(&Column {
                name: f.column.clone(),
                scale: 1.0,
                offset: 0.0,
                relative: false,
                line: f.line,
            })?,
            f,
        )),
        None => None,
    };
    enum Plan {
        Joints(Vec<String>, [Vec<Resolved>; 3]),
        Imu([Resolved; 3]),
    }
    let mut plans = Vec::new();
    let mut writer = BagWriter::create(out, opts)?;
    for t in &mapping.topics {
        let (type_name, definition, plan) = match &t.fields {
            Fields::JointState {
                names,
                position,
                velocity,
                effort,
            } => (
                JointState::ros_name(),
                JointState::definition(),
                Plan::Joints(
                    names.clone(),
                    [
                        position.iter().map(resolve).collect::<Result<_, _>>()?,
                        velocity.iter().map(resolve).collect::<Result<_, _>>()?,
                        effort.iter().map(resolve).collect::<Result<_, _>>()?,
                    ],
                ),
            ),
            Fields::Imu { rpy } => (
                Imu::ros_name(),
                Imu::definition(),
                Plan::Imu([resolve(&rpy[0])?, resolve(&rpy[1])?, resolve(&rpy[2])?]),
            ),
        };
        let id = writer.add_topic(TopicSpec {
            name: t.topic.clone(),
            type_name,
            qos: vec![TopicQos::default()],
            type_hash: String::new(),
            definition: Some(definition),
        });
        plans.push((id, t, plan));
    }
    for record in reader.records() {
        let record = record.map_err(|e| csv_error(csv_name, &e))?;
        let lineno = record.position().map_or(0, |p| p.line());
        let fields: Vec<&str> = record.iter().collect();
        if fields.iter().all(|f| f.is_empty()) {
            continue;
        }
        let number = |index: usize| -> Result<f64, BagError> {
            fields[index]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    BagError::Usage(format!(
                        "{csv_name}:{lineno}: column `{}`: `{}` is not a finite number",
                        header[index], fields[index]
                    ))
                })
        };
        if let Some((index, f)) = filter {
            let v = number(index)?;
            let keep = match f.op {
                Op::Eq => v == f.value,
                Op::Ne => v != f.value,
                Op::Lt => v < f.value,
                Op::Le => v <= f.value,
                Op::Gt => v > f.value,
                Op::Ge => v >= f.value,
            };
            if !keep {
                continue;
            }
        }
        let ns = decimal_to_ns(fields[time_index]).ok_or_else(|| {
            BagError::Usage(format!(
                "{csv_name}:{lineno}: column `{}`: `{}` is not a time in seconds (digits, at most 9 decimals)",
                header[time_index], fields[time_index]
            ))
        })?;
        let stamp = Time {
            sec: ns.div_euclid(1_000_000_000) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        };
        for (id, t, plan) in plans.iter_mut() {
            let header = Header {
                stamp,
                frame_id: t.frame_id.clone(),
            };
            let bytes = match plan {
                Plan::Joints(names, [pos, vel, eff]) => {
                    let take = |cols: &mut Vec<Resolved>| -> Result<Vec<f64>, BagError> {
                        cols.iter_mut()
                            .map(|c| Ok(c.value(number(c.index)?)))
                            .collect()
                    };
                    crate::cdr::encode(&JointState {
                        header,
                        name: names.clone(),
                        position: take(pos)?,
                        velocity: take(vel)?,
                        effort: take(eff)?,
                    })
                }
                Plan::Imu(rpy) => {
                    let mut v = [0.0; 3];
                    for (k, c) in rpy.iter_mut().enumerate() {
                        v[k] = c.value(number(c.index)?);
                    }
                    let mut no_data = [0.0; 9];
                    no_data[0] = -1.0; // sensor_msgs/Imu: -1 = not measured
                    crate::cdr::encode(&Imu {
                        header,
                        orientation: quaternion_zyx(v[0], v[1], v[2]),
                        orientation_covariance: [0.0; 9],
                        angular_velocity: Default::default(),
                        angular_velocity_covariance: no_data,
                        linear_acceleration: Default::default(),
                        linear_acceleration_covariance: no_data,
                    })
                }
            };
            writer.write(*id, ns, ns, &bytes)?;
        }
    }
    writer.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimal_times_are_exact() {
        assert_eq!(decimal_to_ns("60.1235"), Some(60_123_500_000));
        assert_eq!(decimal_to_ns("0.000000001"), Some(1));
        assert_eq!(decimal_to_ns("12"), Some(12_000_000_000));
        assert_eq!(decimal_to_ns("-1.5"), Some(-1_500_000_000));
        assert_eq!(decimal_to_ns("1.0000000001"), None);
        assert_eq!(decimal_to_ns("1e3"), None);
        assert_eq!(decimal_to_ns(""), None);
    }

    #[test]
    fn the_quaternion_is_rz_ry_rx() {
        let q = quaternion_zyx(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert!((q.z - 0.5f64.sqrt()).abs() < 1e-15 && (q.w - 0.5f64.sqrt()).abs() < 1e-15);
        let q = quaternion_zyx(0.3, -0.2, 0.1);
        let n = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
        assert!((n - 1.0).abs() < 1e-15);
    }

    #[test]
    fn mapping_errors_name_the_line() {
        let text = "time_column: t\nfilter: segment = 1\ntopics: []\n";
        let e = parse_mapping(text, "m.yaml").unwrap_err().to_string();
        assert!(
            e.contains("m.yaml:2:") && e.contains("COLUMN OP NUMBER"),
            "{e}"
        );
        let text = "time_column: t\ntopics:\n  - topic: /j\n    type: sensor_msgs/msg/JointState\n    names: [a, b]\n    position: [x]\n";
        let e = parse_mapping(text, "m.yaml").unwrap_err().to_string();
        assert!(
            e.contains("m.yaml:6:") && e.contains("1 columns for 2"),
            "{e}"
        );
    }

    #[test]
    fn a_row_that_does_not_parse_names_its_line() {
        let mapping = parse_mapping(
            "time_column: t\nfilter: seg == 1\ntopics:\n  - topic: /j\n    type: sensor_msgs/msg/JointState\n    names: [a]\n    position: [{column: x, scale: 2.0, relative: true}]\n",
            "m.yaml",
        )
        .unwrap();
        let dir = std::env::temp_dir().join(format!("taut-import-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let bag = dir.join("b");
        std::fs::create_dir_all(&dir).unwrap();
        let e = import_csv(
            &mapping,
            "t,seg,x\n0.1,1,3\n0.2,1,abc\n",
            "log.csv",
            &bag,
            WriterOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("log.csv:3:") && e.contains("`x`") && e.contains("abc"),
            "{e}"
        );
        assert!(!bag.exists(), "a failed import leaves nothing");
        let meta = import_csv(
            &mapping,
            "t,seg,x\n0.1,0,9\n0.1,1,3\n0.25,1,4\n",
            "log.csv",
            &bag,
            WriterOptions::default(),
        )
        .unwrap();
        assert_eq!(meta.message_count, 2);
        let msgs = crate::Bag::open(&bag).unwrap().messages().unwrap();
        let js: JointState = crate::cdr::decode(&msgs[1].data).unwrap();
        assert_eq!(js.position, vec![2.0]); // (4 - 3) * 2
        assert_eq!(msgs[1].log_time_ns, 250_000_000);
        assert_eq!(
            (js.header.stamp.sec, js.header.stamp.nanosec),
            (0, 250_000_000)
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn quoted_fields_crlf_and_a_bom_read_and_header_errors_name_the_line() {
        let mapping = parse_mapping(
            "time_column: t\ntopics:\n  - topic: /j\n    type: sensor_msgs/msg/JointState\n    names: [a]\n    position: [\"x y\"]\n",
            "m.yaml",
        )
        .unwrap();
        let dir = std::env::temp_dir().join(format!("taut-import-csv-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let run = |csv: &str, name: &str| {
            import_csv(
                &mapping,
                csv,
                "log.csv",
                &dir.join(name),
                WriterOptions::default(),
            )
        };
        let meta = run(
            "\u{feff}t,\"x y\",note\r\n0.5,1.5,\"a, quoted\r\nnote\"\r\n0.75,2.5,plain\r\n",
            "ok",
        )
        .unwrap();
        assert_eq!(meta.message_count, 2);
        let msgs = crate::Bag::open(dir.join("ok"))
            .unwrap()
            .messages()
            .unwrap();
        let js: JointState = crate::cdr::decode(&msgs[1].data).unwrap();
        assert_eq!(js.position, vec![2.5]);
        assert_eq!(msgs[0].log_time_ns, 500_000_000);
        // A row one field short, on line 4 (the quoted note spans 2-3).
        let e = run("t,\"x y\",note\n0.5,1.5,\"a\nb\"\n0.75,2.5\n", "short")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("log.csv:4:") && e.contains("2 fields, the header has 3"),
            "{e}"
        );
        let e = run("t,\"x y\",t\n0.5,1,2\n", "twice")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("log.csv:1:") && e.contains("`t` appears twice"),
            "{e}"
        );
        let e = run("t,,\"x y\"\n0.5,1,2\n", "unnamed")
            .unwrap_err()
            .to_string();
        assert!(e.contains("log.csv:1:") && e.contains("column 2"), "{e}");
        let e = run("t,y\n0.5,1\n", "missing").unwrap_err().to_string();
        assert!(e.contains("m.yaml:6") && e.contains("`x y`"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
