//! `taut service call NAME TYPE`: calls a ROS 2 service, as `ros2 service
//! call` does, for the services taut serves whose requests have no fields:
//! the player's (rosbag2_interfaces/srv/Pause, Resume, TogglePaused,
//! IsPaused). Prints the response as one JSON line.

use std::time::Duration;

use clap::Subcommand;
use taut_ros::player::{PlayerRequest, call_player};
use taut_ros::raw::RawParticipant;

use crate::Failure;

#[derive(Subcommand)]
pub enum ServiceCommand {
    /// Call SERVICE (e.g. /rosbag2_player/pause) of TYPE
    /// (rosbag2_interfaces/srv/Pause) and print the response.
    Call {
        service: String,
        #[arg(value_name = "TYPE")]
        type_name: String,
        /// Seconds to wait for the service to answer.
        #[arg(long, default_value_t = 5.0)]
        timeout: f64,
    },
}

pub fn run(cmd: ServiceCommand) -> Result<(), Failure> {
    let ServiceCommand::Call {
        service,
        type_name,
        timeout,
    } = cmd;
    let request = PlayerRequest::from_type(&type_name).ok_or_else(|| {
        Failure::Input(format!(
            "{type_name}: taut calls rosbag2_interfaces/srv/{{Pause,Resume,TogglePaused,IsPaused}}"
        ))
    })?;
    let Some((node, name)) = service.rsplit_once('/') else {
        return Err(Failure::Input(format!("{service}: expected /NODE/SERVICE")));
    };
    if name != request.service() || node.is_empty() {
        return Err(Failure::Input(format!(
            "{service}: a {type_name} service is named /NODE/{}",
            request.service()
        )));
    }
    let timeout = Duration::try_from_secs_f64(timeout)
        .map_err(|_| Failure::Input(format!("--timeout {timeout}: expected seconds")))?;
    let (_, config) =
        taut_ros::configure(&[], "taut_service", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let dds = RawParticipant::new(config.domain_id, config.networks)
        .map_err(|e| Failure::Compute(e.to_string()))?;
    let answer =
        call_player(&dds, node, request, timeout).map_err(|e| Failure::Compute(e.to_string()))?;
    match answer {
        Some(paused) => println!("{}", serde_json::json!({ "paused": paused })),
        None => println!("{{}}"),
    }
    Ok(())
}
