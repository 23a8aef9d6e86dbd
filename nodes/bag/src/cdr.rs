//! CDR with its encapsulation header, as bags store messages.

use byteorder::{BigEndian, LittleEndian};
use serde::Serialize;
use serde::de::DeserializeOwned;

const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Little-endian CDR with the 4-byte header.
pub fn encode<T: Serialize>(value: &T) -> Vec<u8> {
    let body =
        cdr_encoding::to_vec::<T, LittleEndian>(value).expect("taut_msgs types always serialize");
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&CDR_LE);
    out.extend_from_slice(&body);
    out
}

/// Decodes a serialized message (either byte order).
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    if bytes.len() < 4 {
        return Err(format!("{} bytes: no encapsulation header", bytes.len()));
    }
    let body = &bytes[4..];
    let decoded = match bytes[1] {
        0x01 => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        0x00 => cdr_encoding::from_bytes::<T, BigEndian>(body),
        _ => {
            return Err(format!(
                "encapsulation {:02x?} is not plain CDR",
                &bytes[..2]
            ));
        }
    };
    decoded.map(|(v, _)| v).map_err(|e| e.to_string())
}

/// A message of a type taut knows, decoded to JSON with the .msg field
/// names (for `taut bag` tools and for checking readers against each
/// other). None for other types.
pub fn to_json(type_name: &str, bytes: &[u8]) -> Option<Result<serde_json::Value, String>> {
    use taut_msgs::*;
    macro_rules! dispatch {
        ($($ty:ident),*) => {
            $(if type_name == <$ty as RosMessage>::ros_name() {
                return Some(decode::<$ty>(bytes).map(|m| {
                    serde_json::to_value(&m).expect("messages are plain data")
                }));
            })*
        };
    }
    taut_msgs::for_all_messages!(dispatch);
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use taut_msgs::{Header, JointState, Time};

    #[test]
    fn joint_state_round_trips_with_the_ros_layout() {
        let m = JointState {
            header: Header {
                stamp: Time {
                    sec: 60,
                    nanosec: 123_500_000,
                },
                frame_id: "a".into(),
            },
            name: vec!["c1".into()],
            position: vec![1.5],
            velocity: vec![],
            effort: vec![2.0],
        };
        let bytes = encode(&m);
        // header, sec, nanosec, frame_id (len 2 = "a\0"), pad, names...
        assert_eq!(&bytes[..4], &CDR_LE);
        assert_eq!(&bytes[4..8], &60i32.to_le_bytes());
        assert_eq!(&bytes[12..16], &2u32.to_le_bytes());
        assert_eq!(decode::<JointState>(&bytes).unwrap(), m);
        assert!(decode::<JointState>(&bytes[..3]).is_err());
    }
}
