//! A client of another node's ROS 2 parameter services (what `ros2 param`
//! does): list, get, set, and a dump as a params file `--params-file`
//! loads back.

use std::time::{Duration, Instant};

use ros2_client::parameters::raw;
use ros2_client::rcl_interfaces::{
    GetParametersRequest, GetParametersResponse, ListParametersRequest, ListParametersResponse,
    SetParametersRequest, SetParametersResponse,
};
use ros2_client::{Client, Message};

use crate::params::ParamValue;
use crate::runtime::{from_ros_value, node_client, to_ros_value};

/// The parameter services' package.
const RCL: &str = "rcl_interfaces";
use crate::{RosError, RosNode};

pub struct ParamClient {
    target: String,
    list: Client<ListParametersRequest, ListParametersResponse>,
    get: Client<GetParametersRequest, GetParametersResponse>,
    set: Client<SetParametersRequest, SetParametersResponse>,
}

impl ParamClient {
    /// Clients of node `target`'s (`/ns/name`) parameter services.
    pub fn new(node: &mut RosNode, target: &str) -> Result<Self, RosError> {
        let target = target.trim_end_matches('/').to_string();
        let t = &target;
        Ok(Self {
            list: node_client(node.inner(), t, ("list_parameters", RCL, "ListParameters"))?,
            get: node_client(node.inner(), t, ("get_parameters", RCL, "GetParameters"))?,
            set: node_client(node.inner(), t, ("set_parameters", RCL, "SetParameters"))?,
            target,
        })
    }

    /// Every parameter with its value, by name.
    pub fn all(&self, timeout: Duration) -> Result<Vec<(String, ParamValue)>, RosError> {
        let deadline = Instant::now() + timeout;
        let names = call(
            &self.list,
            &self.target,
            "list_parameters",
            deadline,
            || ListParametersRequest {
                prefixes: vec![],
                depth: 0,
            },
        )?
        .result
        .names;
        let values = call(&self.get, &self.target, "get_parameters", deadline, || {
            GetParametersRequest {
                names: names.clone(),
            }
        })?
        .values;
        Ok(names
            .into_iter()
            .zip(values)
            .filter_map(|(n, v)| Some((n, from_ros_value(&v.into())?)))
            .collect())
    }

    /// Sets each of `params`; per parameter, Ok or the node's reason.
    pub fn set(
        &self,
        params: &[(String, ParamValue)],
        timeout: Duration,
    ) -> Result<Vec<Result<(), String>>, RosError> {
        let request = SetParametersRequest {
            parameter: params
                .iter()
                .map(|(name, v)| raw::Parameter {
                    name: name.clone(),
                    value: to_ros_value(v).into(),
                })
                .collect(),
        };
        let deadline = Instant::now() + timeout;
        let results = call(&self.set, &self.target, "set_parameters", deadline, || {
            request.clone()
        })?
        .results;
        Ok(results
            .into_iter()
            .map(|r| if r.successful { Ok(()) } else { Err(r.reason) })
            .collect())
    }
}

/// Sends `request()` until the service is discovered and answers (each try
/// waits 300 ms), or `deadline`.
pub(crate) fn call<Req: Message + Clone + 'static, Resp: Message + 'static>(
    client: &Client<Req, Resp>,
    target: &str,
    service: &str,
    deadline: Instant,
    request: impl Fn() -> Req,
) -> Result<Resp, RosError> {
    while Instant::now() < deadline {
        if let Ok(id) = client.send_request(request()) {
            let resend = (Instant::now() + Duration::from_millis(300)).min(deadline);
            while Instant::now() < resend {
                while let Ok(Some((rid, resp))) = client.receive_response() {
                    if rid == id {
                        return Ok(resp);
                    }
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        } else {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    Err(RosError::Timeout(format!(
        "{target}: no answer from {service}"
    )))
}

/// Node `fqn`'s parameters as a ROS 2 params file (`ros2 param dump`'s
/// layout: `/ns/node: ros__parameters:`, dotted names nested), which
/// `--params-file` loads back to the same values and types.
pub fn params_yaml(fqn: &str, params: &[(String, ParamValue)]) -> String {
    let mut sorted: Vec<&(String, ParamValue)> = params.iter().collect();
    sorted.sort_by(|a, b| a.0.cmp(&b.0));
    let mut out = format!("{fqn}:\n  ros__parameters:\n");
    let mut open: Vec<&str> = Vec::new();
    for (name, value) in sorted {
        let parts: Vec<&str> = name.split('.').collect();
        let (leaf, path) = parts.split_last().expect("split gives one part");
        let common = open.iter().zip(path).take_while(|(a, b)| a == b).count();
        open.truncate(common);
        for p in &path[common..] {
            out += &format!("{}{p}:\n", "  ".repeat(2 + open.len()));
            open.push(p);
        }
        out += &format!(
            "{}{leaf}: {}\n",
            "  ".repeat(2 + open.len()),
            yaml_value(value)
        );
    }
    out
}

fn yaml_value(v: &ParamValue) -> String {
    // Doubles keep a '.' or an exponent (`{:?}`), so they read back as
    // doubles; strings are double-quoted (JSON's escapes are YAML's).
    let s = |t: &str| serde_json::Value::from(t).to_string();
    let list = |items: Vec<String>| format!("[{}]", items.join(", "));
    match v {
        ParamValue::Bool(b) => b.to_string(),
        ParamValue::Integer(i) => i.to_string(),
        ParamValue::Double(d) => format!("{d:?}"),
        ParamValue::String(t) => s(t),
        ParamValue::BoolArray(a) => list(a.iter().map(|b| b.to_string()).collect()),
        ParamValue::IntegerArray(a) => list(a.iter().map(|i| i.to_string()).collect()),
        ParamValue::DoubleArray(a) => list(a.iter().map(|d| format!("{d:?}")).collect()),
        ParamValue::StringArray(a) => list(a.iter().map(|t| s(t)).collect()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Parameters;

    #[test]
    fn a_dump_loads_back_to_the_same_values_and_types() {
        let given = vec![
            ("htlca_tau".to_string(), ParamValue::Double(1.0)),
            ("base_id".to_string(), ParamValue::Integer(2)),
            ("htlca".to_string(), ParamValue::Bool(true)),
            (
                "robot".to_string(),
                ParamValue::String("params/a: b.yaml".into()),
            ),
            (
                "ekf.process_noise".to_string(),
                ParamValue::DoubleArray(vec![1e-6, 0.5, 2.0]),
            ),
            (
                "ekf.initial_pose_variance".to_string(),
                ParamValue::DoubleArray(vec![0.0]),
            ),
            (
                "frames.world".to_string(),
                ParamValue::String("world".into()),
            ),
            (
                "names".to_string(),
                ParamValue::StringArray(vec!["a".into(), "b c".into()]),
            ),
        ];
        let text = params_yaml("/base_2/base", &given);
        let loaded = Parameters::load(&[("dump.yaml".into(), text.clone())], &[], "/base_2/base")
            .unwrap_or_else(|e| panic!("{e}\n{text}"));
        let mut want = given.clone();
        want.sort_by(|a, b| a.0.cmp(&b.0));
        assert_eq!(loaded.all(), want, "{text}");
    }
}
