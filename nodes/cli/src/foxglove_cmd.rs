//! `taut foxglove`: the fleet live in Foxglove. A bridge that subscribes to
//! every ROS topic it discovers whose type taut knows, and serves them over
//! the Foxglove WebSocket protocol (the `foxglove` crate's server, on its
//! own tokio runtime) with their ros2msg schemas, CDR as recorded: what
//! foxglove_bridge does for a ROS 2 graph. `taut fleet run --foxglove` and
//! `taut <node> --foxglove` start it next to the nodes.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use taut_ros::raw::{RawParticipant, RawReader};
use taut_ros::{configure, should_stop, shutdown_flag};

use crate::Failure;

/// `HOST:PORT` of `--foxglove`.
pub fn parse_bind(text: &str) -> Result<(String, u16), Failure> {
    let bad = || {
        Failure::Input(format!(
            "--foxglove {text}: expected HOST:PORT, e.g. 127.0.0.1:8765"
        ))
    };
    let (host, port) = text.rsplit_once(':').ok_or_else(bad)?;
    let port: u16 = port.parse().map_err(|_| bad())?;
    if host.is_empty() {
        return Err(bad());
    }
    Ok((host.to_string(), port))
}

struct Forwarded {
    reader: RawReader,
    channel: Arc<foxglove::RawChannel>,
}

/// Serves the graph's topics (`only`: just these, if given) on `bind`
/// until SIGINT/SIGTERM or `stop`.
pub fn bridge(
    bind: &str,
    only: Option<Vec<String>>,
    stop: Option<Arc<std::sync::atomic::AtomicBool>>,
) -> Result<(), Failure> {
    let (host, port) = parse_bind(bind)?;
    let (_, cfg) =
        configure(&[], "foxglove_bridge", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let participant = RawParticipant::new(cfg.domain_id, cfg.networks.clone())
        .map_err(|e| Failure::Compute(e.to_string()))?;
    let stop = match stop {
        Some(s) => s,
        None => shutdown_flag().map_err(|e| Failure::Compute(e.to_string()))?,
    };
    let context = foxglove::Context::new();
    let server = foxglove::WebSocketServer::new()
        .name("taut")
        .bind(host.clone(), port)
        .context(&context)
        .start_blocking()
        .map_err(|e| Failure::Input(format!("--foxglove {bind}: {e}")))?;
    log::info!("Foxglove WebSocket server on ws://{host}:{}", server.port());
    let mut forwarded: BTreeMap<String, Forwarded> = BTreeMap::new();
    let mut unknown: std::collections::BTreeSet<String> = Default::default();
    let mut last_discovery = Instant::now() - Duration::from_secs(1);
    while !should_stop(&stop) {
        if last_discovery.elapsed() >= Duration::from_millis(200) {
            last_discovery = Instant::now();
            let writers = participant.discovered_writers();
            for w in &writers {
                if forwarded.contains_key(&w.topic)
                    || only.as_ref().is_some_and(|o| !o.contains(&w.topic))
                {
                    continue;
                }
                let Some(definition) = taut_msgs::definition_of(&w.type_name) else {
                    if unknown.insert(w.topic.clone()) {
                        log::warn!(
                            "{} ({}): type unknown to taut, not forwarded",
                            w.topic,
                            w.type_name
                        );
                    }
                    continue;
                };
                let offered: Vec<_> = writers
                    .iter()
                    .filter(|x| x.topic == w.topic)
                    .map(|x| x.qos)
                    .collect();
                let reader = participant
                    .reader(
                        &w.topic,
                        &w.type_name,
                        &taut_bag::record::subscription_qos(&offered),
                    )
                    .map_err(|e| Failure::Compute(e.to_string()))?;
                let channel = foxglove::ChannelBuilder::new(&w.topic)
                    .message_encoding("cdr")
                    .schema(foxglove::Schema::new(
                        w.type_name.clone(),
                        "ros2msg",
                        definition.into_bytes(),
                    ))
                    .context(&context)
                    .build_raw()
                    .map_err(|e| Failure::Compute(format!("{}: {e}", w.topic)))?;
                forwarded.insert(w.topic.clone(), Forwarded { reader, channel });
            }
        }
        let mut got = 0;
        for f in forwarded.values_mut() {
            for _ in 0..256 {
                match f.reader.take() {
                    Ok(Some(sample)) => {
                        let now = std::time::SystemTime::now()
                            .duration_since(std::time::UNIX_EPOCH)
                            .map(|d| d.as_nanos() as u64)
                            .unwrap_or(0);
                        f.channel.log_with_meta(
                            &sample.data.0,
                            foxglove::PartialMetadata {
                                log_time: Some(sample.source_ns.map_or(now, |t| t as u64)),
                            },
                        );
                        got += 1;
                    }
                    Ok(None) => break,
                    Err(e) => return Err(Failure::Compute(e.to_string())),
                }
            }
        }
        if got == 0 {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    server.stop().wait_blocking();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binds_are_host_and_port() {
        assert_eq!(
            parse_bind("127.0.0.1:8765").unwrap(),
            ("127.0.0.1".into(), 8765)
        );
        assert_eq!(parse_bind("[::1]:0").unwrap(), ("[::1]".into(), 0));
        for bad in ["8765", ":8765", "host:", "host:99999"] {
            assert!(parse_bind(bad).is_err(), "{bad}");
        }
    }
}
