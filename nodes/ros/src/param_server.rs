//! A node's ROS 2 parameter services (rcl_interfaces: list, get, get
//! types, describe, set, set atomically) and /parameter_events, served on a
//! thread of their own. Taut serves them itself rather than through
//! ros2-client's spinner, which also opens a /clock reader typed
//! builtin_interfaces/Time (ROS 2's is rosgraph_msgs/Clock).
//!
//! A set is taken only for a live parameter of the same type, and only if
//! the node's whole parameter struct still reads ([`Store::set`]); every
//! other parameter is read at start-up. Pure [`Store`], thin thread.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use ros2_client::parameters::raw;
use ros2_client::rcl_interfaces::*;
use ros2_client::{Message, Name};

use crate::RosError;
use crate::params::{ParamValue, Parameters};
use crate::runtime::{ParamsCheck, from_ros_value, to_ros_value};

/// rcl_interfaces/msg/ParameterType of a value.
fn type_code(v: &ParamValue) -> u8 {
    match v {
        ParamValue::Bool(_) => 1,
        ParamValue::Integer(_) => 2,
        ParamValue::Double(_) => 3,
        ParamValue::String(_) => 4,
        ParamValue::BoolArray(_) => 6,
        ParamValue::IntegerArray(_) => 7,
        ParamValue::DoubleArray(_) => 8,
        ParamValue::StringArray(_) => 9,
    }
}

/// The parameters of a node and what may change while it runs.
pub struct Store {
    params: Parameters,
    live: &'static [&'static str],
    check: Option<ParamsCheck>,
    /// A set was taken since [`Store::take_changed`] last looked.
    changed: bool,
}

impl Store {
    pub fn new(
        params: Parameters,
        live: &'static [&'static str],
        check: Option<ParamsCheck>,
    ) -> Self {
        Self {
            params,
            live,
            check,
            changed: false,
        }
    }

    pub fn get(&self, name: &str) -> Option<ParamValue> {
        self.params.get(name).map(|(v, _)| v)
    }

    pub fn names(&self) -> Vec<String> {
        self.params.all().into_iter().map(|(k, _)| k).collect()
    }

    pub fn is_live(&self, name: &str) -> bool {
        self.check.is_some() && self.live.contains(&name)
    }

    /// Sets `name` to `value` if it is live, of the same type, and the
    /// node's parameters still read with it; else the reason, and nothing
    /// changes.
    pub fn set(&mut self, name: &str, value: ParamValue) -> Result<(), String> {
        let mut candidate = self.params.clone();
        Self::check_one(self, &mut candidate, name, value)?;
        self.params = candidate;
        self.changed = true;
        Ok(())
    }

    /// All of `params` or none.
    pub fn set_all(&mut self, params: &[(String, ParamValue)]) -> Result<(), String> {
        let mut candidate = self.params.clone();
        for (name, value) in params {
            Self::check_one(self, &mut candidate, name, value.clone())?;
        }
        self.params = candidate;
        // An empty set changes nothing: it must not hide an earlier set
        // the node has not taken yet.
        self.changed |= !params.is_empty();
        Ok(())
    }

    fn check_one(
        &self,
        candidate: &mut Parameters,
        name: &str,
        value: ParamValue,
    ) -> Result<(), String> {
        let Some((old, _)) = candidate.get(name) else {
            return Err(format!("`{name}` is not a parameter of this node"));
        };
        if old == value {
            return Ok(());
        }
        if type_code(&old) != type_code(&value) {
            return Err(format!(
                "`{name}` is of type {}, not {}",
                old.type_name(),
                value.type_name()
            ));
        }
        if !self.is_live(name) {
            return Err(format!(
                "`{name}` is read at start-up: restart the node with -p {name}:=VALUE"
            ));
        }
        candidate.set(name, value);
        if let Some(check) = &self.check {
            check(candidate)?;
        }
        Ok(())
    }

    /// The parameters if a set was taken since the last call.
    pub fn take_changed(&mut self) -> Option<Parameters> {
        std::mem::take(&mut self.changed).then(|| self.params.clone())
    }

    /// ListParameters: names under `prefixes` (all if none), at most
    /// `depth` levels below them (0: any), and their prefixes.
    pub fn list(&self, prefixes: &[String], depth: u64) -> ListParametersResult {
        let names: Vec<String> = self
            .names()
            .into_iter()
            .filter(|n| {
                let below = |p: &str| {
                    if p.is_empty() {
                        Some(n.as_str())
                    } else {
                        n.strip_prefix(p).and_then(|r| r.strip_prefix('.'))
                    }
                };
                let under: Vec<&str> = if prefixes.is_empty() {
                    vec![n.as_str()]
                } else {
                    prefixes.iter().filter_map(|p| below(p)).collect()
                };
                under
                    .iter()
                    .any(|rest| depth == 0 || (rest.matches('.').count() as u64) < depth)
            })
            .collect();
        let prefixes: BTreeSet<String> = names
            .iter()
            .filter_map(|n| n.rsplit_once('.').map(|(p, _)| p.to_string()))
            .collect();
        ListParametersResult {
            names,
            prefixes: prefixes.into_iter().collect(),
        }
    }
}

/// `/ns/node/<service>`, parsed: a parameter service's name.
pub(crate) fn parameter_service(node: &str, service: &str) -> Result<(String, Name), RosError> {
    let full = format!("{}/{service}", node.trim_end_matches('/'));
    let name = Name::parse(&full).map_err(|e| RosError::Name {
        name: full.clone(),
        message: format!("{e:?}"),
    })?;
    Ok((full, name))
}

fn raw_value(v: Option<ParamValue>) -> raw::ParameterValue {
    match v {
        Some(v) => to_ros_value(&v).into(),
        None => ros2_client::ParameterValue::NotSet.into(),
    }
}

fn describe(store: &Store, name: &str) -> raw::ParameterDescriptor {
    let value = store.get(name);
    raw::ParameterDescriptor {
        name: name.to_string(),
        r#type: value.as_ref().map_or(0, type_code),
        description: String::new(),
        additional_constraints: if store.is_live(name) {
            "may change while the node runs".into()
        } else {
            "read at start-up".into()
        },
        read_only: !store.is_live(name),
        dynamic_typing: false,
        floating_point_range: vec![],
        integer_range: vec![],
    }
}

type Srv<Req, Resp> = ros2_client::Server<Req, Resp>;

/// Says on /parameter_events what a set took.
type Announce<'a> = &'a dyn Fn(&[(String, ParamValue)]);

/// The six rcl_interfaces parameter services of one node.
struct Servers {
    list: Srv<ListParametersRequest, ListParametersResponse>,
    get: Srv<GetParametersRequest, GetParametersResponse>,
    types: Srv<GetParameterTypesRequest, GetParameterTypesResponse>,
    describe: Srv<DescribeParametersRequest, DescribeParametersResponse>,
    set: Srv<SetParametersRequest, SetParametersResponse>,
    set_atomically: Srv<SetParametersRequest, SetParametersAtomicallyResponse>,
}

fn server<Req: Message + Clone + 'static, Resp: Message + 'static>(
    node: &mut ros2_client::Node,
    fqn: &str,
    service: &str,
    ty: &str,
) -> Result<Srv<Req, Resp>, RosError> {
    crate::runtime::node_server(node, fqn, (service, "rcl_interfaces", ty))
}

/// A parameter of a set request as ours (an unset value is refused).
fn plain(p: &raw::Parameter) -> Result<(String, ParamValue), String> {
    let v: ros2_client::ParameterValue = p.value.clone().into();
    from_ros_value(&v)
        .map(|v| (p.name.clone(), v))
        .ok_or_else(|| format!("`{}`: no value", p.name))
}

impl Servers {
    fn open(node: &mut ros2_client::Node, fqn: &str) -> Result<Self, RosError> {
        Ok(Self {
            list: server(node, fqn, "list_parameters", "ListParameters")?,
            get: server(node, fqn, "get_parameters", "GetParameters")?,
            types: server(node, fqn, "get_parameter_types", "GetParameterTypes")?,
            describe: server(node, fqn, "describe_parameters", "DescribeParameters")?,
            set: server(node, fqn, "set_parameters", "SetParameters")?,
            set_atomically: server(
                node,
                fqn,
                "set_parameters_atomically",
                "SetParametersAtomically",
            )?,
        })
    }

    /// Answers every request that came (the reads); true if any did.
    fn answer_reads(&self, store: &Mutex<Store>) -> bool {
        let lock = || store.lock().unwrap_or_else(|e| e.into_inner());
        let mut busy = false;
        while let Ok(Some((id, req))) = self.list.receive_request() {
            let result = lock().list(&req.prefixes, req.depth);
            let _ = self
                .list
                .send_response(id, ListParametersResponse { result });
            busy = true;
        }
        while let Ok(Some((id, req))) = self.get.receive_request() {
            let s = lock();
            let values = req.names.iter().map(|n| raw_value(s.get(n))).collect();
            let _ = self.get.send_response(id, GetParametersResponse { values });
            busy = true;
        }
        while let Ok(Some((id, req))) = self.types.receive_request() {
            let s = lock();
            let values = (req.names.iter())
                .map(|n| s.get(n).as_ref().map_or(0, type_code))
                .collect();
            let _ = self
                .types
                .send_response(id, GetParameterTypesResponse { values });
            busy = true;
        }
        while let Ok(Some((id, req))) = self.describe.receive_request() {
            let s = lock();
            let values = req.names.iter().map(|n| describe(&s, n)).collect();
            let _ = self
                .describe
                .send_response(id, DescribeParametersResponse { values });
            busy = true;
        }
        busy
    }

    /// Answers every set that came, announcing what was taken; true if
    /// any came.
    fn answer_sets(&self, store: &Mutex<Store>, announce: Announce<'_>) -> bool {
        let lock = || store.lock().unwrap_or_else(|e| e.into_inner());
        let mut busy = false;
        while let Ok(Some((id, req))) = self.set.receive_request() {
            let mut taken = Vec::new();
            let results = (req.parameter.iter())
                .map(|p| {
                    let r = plain(p).and_then(|(n, v)| {
                        lock().set(&n, v.clone())?;
                        taken.push((n, v));
                        Ok(())
                    });
                    raw::SetParametersResult {
                        successful: r.is_ok(),
                        reason: r.err().unwrap_or_default(),
                    }
                })
                .collect();
            let _ = self
                .set
                .send_response(id, SetParametersResponse { results });
            if !taken.is_empty() {
                announce(&taken);
            }
            busy = true;
        }
        while let Ok(Some((id, req))) = self.set_atomically.receive_request() {
            let all: Result<Vec<_>, String> = req.parameter.iter().map(plain).collect();
            let r = all.and_then(|all| lock().set_all(&all).map(|()| all));
            let result = raw::SetParametersResult {
                successful: r.is_ok(),
                reason: r.as_ref().err().cloned().unwrap_or_default(),
            };
            let _ =
                (self.set_atomically).send_response(id, SetParametersAtomicallyResponse { result });
            if let Ok(all) = r {
                announce(&all);
            }
            busy = true;
        }
        busy
    }
}

/// Serves node `fqn`'s parameter services from `store` on a thread until
/// `stop`; `clock` stamps the events.
pub fn serve(
    node: &mut ros2_client::Node,
    context: &ros2_client::Context,
    fqn: &str,
    store: Arc<Mutex<Store>>,
    stop: Arc<AtomicBool>,
    clock: crate::logging::Clock,
) -> Result<(), RosError> {
    let servers = Servers::open(node, fqn)?;
    let events = node
        .create_publisher::<raw::ParameterEvent>(&context.get_parameter_events_topic(), None)
        .map_err(|e| RosError::Dds(format!("/parameter_events: {e}")))?;
    let fqn = fqn.to_string();
    let announce = move |changed: &[(String, ParamValue)]| {
        let _ = events.publish(raw::ParameterEvent {
            stamp: ros2_client::builtin_interfaces::Time::from_nanos((clock() * 1e9) as i64),
            node: fqn.clone(),
            new_parameters: vec![],
            changed_parameters: changed
                .iter()
                .map(|(n, v)| raw::Parameter {
                    name: n.clone(),
                    value: to_ros_value(v).into(),
                })
                .collect(),
            deleted_parameters: vec![],
        });
    };
    std::thread::Builder::new()
        .name("ros-parameters".into())
        .spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let read = servers.answer_reads(&store);
                if !(servers.answer_sets(&store, &announce) || read) {
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        })
        .map_err(|e| RosError::Dds(format!("parameter thread: {e}")))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store() -> Store {
        let mut p = Parameters::default();
        for (k, v) in [
            ("rate", ParamValue::Double(500.0)),
            ("htlca_tau", ParamValue::Double(0.1)),
            ("ekf.process_noise", ParamValue::DoubleArray(vec![1.0])),
            ("ekf.gyro_variance", ParamValue::Double(1.0)),
        ] {
            p.set(k, v);
        }
        let check: ParamsCheck = Box::new(|p| match p.get("htlca_tau") {
            Some((ParamValue::Double(t), _)) if t <= 0.0 => {
                Err(format!("htlca_tau: must be positive (got {t})"))
            }
            _ => Ok(()),
        });
        Store::new(p, &["htlca_tau"], Some(check))
    }

    #[test]
    fn a_set_is_taken_only_for_a_live_value_that_reads() {
        let mut s = store();
        assert_eq!(s.set("htlca_tau", ParamValue::Double(0.3)), Ok(()));
        assert!(s.take_changed().is_some() && s.take_changed().is_none());
        let e = s.set("htlca_tau", ParamValue::Double(-1.0)).unwrap_err();
        assert!(e.contains("must be positive"), "{e}");
        let e = s
            .set("htlca_tau", ParamValue::String("fast".into()))
            .unwrap_err();
        assert!(e.contains("of type double, not string"), "{e}");
        let e = s.set("rate", ParamValue::Double(100.0)).unwrap_err();
        assert!(e.contains("read at start-up"), "{e}");
        let e = s.set("ratee", ParamValue::Double(100.0)).unwrap_err();
        assert!(e.contains("not a parameter"), "{e}");
        // The same value is no change, for any parameter.
        assert_eq!(s.set("rate", ParamValue::Double(500.0)), Ok(()));
        assert_eq!(s.get("htlca_tau"), Some(ParamValue::Double(0.3)));
        // All or nothing.
        let both = [
            ("htlca_tau".to_string(), ParamValue::Double(0.2)),
            ("rate".to_string(), ParamValue::Double(1.0)),
        ];
        assert!(s.set_all(&both).is_err());
        assert_eq!(s.get("htlca_tau"), Some(ParamValue::Double(0.3)));
    }

    #[test]
    fn an_empty_atomic_set_keeps_an_earlier_set_for_the_node() {
        let mut s = store();
        assert_eq!(s.set("htlca_tau", ParamValue::Double(0.3)), Ok(()));
        assert_eq!(s.set_all(&[]), Ok(()));
        let taken = s.take_changed().expect("the first set is still to take");
        assert_eq!(
            taken.get("htlca_tau").map(|(v, _)| v),
            Some(ParamValue::Double(0.3))
        );
        assert!(s.take_changed().is_none());
        // And an empty set alone is no change.
        assert_eq!(s.set_all(&[]), Ok(()));
        assert!(s.take_changed().is_none());
    }

    #[test]
    fn lists_by_prefix_and_depth_as_ros_does() {
        let s = store();
        let all = s.list(&[], 0);
        assert_eq!(all.names.len(), 4);
        assert_eq!(all.prefixes, ["ekf"]);
        let ekf = s.list(&["ekf".into()], 0);
        assert_eq!(ekf.names, ["ekf.gyro_variance", "ekf.process_noise"]);
        let top = s.list(&[], 1);
        assert_eq!(top.names, ["htlca_tau", "rate"]);
    }
}
