//! The load cells' line protocol: a microcontroller reads one HX711-class
//! 24-bit ADC per cable and sends a frame per conversion round, as a text
//! line (readable on any terminal, like NMEA):
//!
//! ```text
//! $TLC,<seq>,<t_us>,<n>,<raw_1>,...,<raw_n>*<crc>\r\n
//! ```
//!
//! - `seq`: frame counter, u32, +1 per frame (wraps): a gap is a lost frame;
//! - `t_us`: the microcontroller's clock at the conversion [us], u32 (wraps);
//! - `n`: channels; `raw_k`: the ADC's signed 24-bit count of channel k
//!   (saturation at -8388608 or 8388607 is an out-of-range reading);
//! - `crc`: CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of the bytes
//!   between `$` and `*`, four upper-case hex digits.
//!
//! The host turns counts into newtons with a tare offset and a gain per
//! channel (`taut hw loadcell tare|calibrate` write them to a params file):
//! T_k = (raw_k - offset_k) / gain_k. Pure: [`Decoder`] takes bytes and
//! gives frames or why a line was refused; `firmware/loadcell/` is the
//! reference sketch that speaks it.

/// ADC counts at which an HX711 saturates.
pub const RAW_MIN: i32 = -8_388_608;
pub const RAW_MAX: i32 = 8_388_607;

/// Longest line accepted [bytes] (16 channels of 8 digits fit easily).
pub const MAX_LINE: usize = 256;

/// A decoded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub sequence: u32,
    pub micros: u32,
    pub raw: Vec<i32>,
}

/// Why a line was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum Refused {
    /// Longer than [`MAX_LINE`] without an end.
    TooLong,
    /// Not `$TLC,...*XXXX`.
    Format(String),
    /// The checksum does not match (garbled on the line).
    Checksum { sent: u16, computed: u16 },
    /// A count outside the 24-bit range, or at its ends (the ADC
    /// saturated: the force is unknown).
    Range { channel: usize, raw: i64 },
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooLong => write!(f, "line longer than {MAX_LINE} bytes"),
            Self::Format(why) => write!(f, "not a load-cell frame: {why}"),
            Self::Checksum { sent, computed } => {
                write!(f, "checksum {sent:04X}, the line gives {computed:04X}")
            }
            Self::Range { channel, raw } => {
                write!(
                    f,
                    "channel {channel}: {raw} is saturated or outside the 24-bit range"
                )
            }
        }
    }
}

/// CRC-16/CCITT-FALSE.
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes {
        crc ^= (b as u16) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// The line of a frame (what the firmware sends), with `\r\n`.
pub fn encode(frame: &Frame) -> String {
    let mut body = format!(
        "TLC,{},{},{}",
        frame.sequence,
        frame.micros,
        frame.raw.len()
    );
    for r in &frame.raw {
        body.push(',');
        body.push_str(&r.to_string());
    }
    format!("${body}*{:04X}\r\n", crc16(body.as_bytes()))
}

/// Parses one line (without its end).
pub fn parse(line: &[u8]) -> Result<Frame, Refused> {
    let bad = |why: &str| Refused::Format(why.to_string());
    let line = std::str::from_utf8(line).map_err(|_| bad("not text"))?;
    let line = line.trim_end_matches('\r');
    let rest = line.strip_prefix('$').ok_or_else(|| bad("no `$`"))?;
    let (body, crc) = rest.rsplit_once('*').ok_or_else(|| bad("no `*`"))?;
    let sent = u16::from_str_radix(crc, 16)
        .ok()
        .filter(|_| crc.len() == 4)
        .ok_or_else(|| bad("the checksum is not 4 hex digits"))?;
    let computed = crc16(body.as_bytes());
    if sent != computed {
        return Err(Refused::Checksum { sent, computed });
    }
    let mut fields = body.split(',');
    if fields.next() != Some("TLC") {
        return Err(bad("not a TLC sentence"));
    }
    let mut number = |what: &str| -> Result<i64, Refused> {
        fields
            .next()
            .ok_or_else(|| bad(&format!("no {what}")))?
            .parse::<i64>()
            .map_err(|_| bad(&format!("{what} is not a number")))
    };
    let sequence = u32::try_from(number("sequence")?).map_err(|_| bad("sequence"))?;
    let micros = u32::try_from(number("time")?).map_err(|_| bad("time"))?;
    let n = usize::try_from(number("channel count")?).map_err(|_| bad("channel count"))?;
    let mut raw = Vec::with_capacity(n);
    for channel in 0..n {
        let v = number(&format!("channel {channel}"))?;
        // The ends are the ADC's saturation: refused as out of range.
        if !(RAW_MIN as i64 + 1..RAW_MAX as i64).contains(&v) {
            return Err(Refused::Range { channel, raw: v });
        }
        raw.push(v as i32);
    }
    if fields.next().is_some() {
        return Err(bad("more channels than its count"));
    }
    Ok(Frame {
        sequence,
        micros,
        raw,
    })
}

/// Splits a byte stream into lines and parses them; counts what it
/// refused and the frames the sequence numbers say were lost.
#[derive(Debug, Clone, Default)]
pub struct Decoder {
    line: Vec<u8>,
    overflow: bool,
    last_sequence: Option<u32>,
    pub frames: u64,
    pub refused: u64,
    pub lost: u64,
    /// Sequence numbers that went back: the board restarted.
    pub restarts: u64,
}

impl Decoder {
    /// Feeds bytes; returns each complete line's frame or refusal.
    pub fn feed(&mut self, bytes: &[u8]) -> Vec<Result<Frame, Refused>> {
        let mut out = Vec::new();
        for &b in bytes {
            if b == b'\n' {
                let line = std::mem::take(&mut self.line);
                let result = if std::mem::take(&mut self.overflow) {
                    Err(Refused::TooLong)
                } else if line.iter().all(|c| c.is_ascii_whitespace()) {
                    continue;
                } else {
                    parse(&line)
                };
                match &result {
                    Ok(f) => {
                        self.frames += 1;
                        if let Some(last) = self.last_sequence {
                            // A step back (or a repeat) is the board's
                            // restart, not 2^31 lost frames.
                            let gap = f.sequence.wrapping_sub(last).wrapping_sub(1);
                            if gap < 1 << 31 {
                                self.lost += u64::from(gap);
                            } else {
                                self.restarts += 1;
                            }
                        }
                        self.last_sequence = Some(f.sequence);
                    }
                    Err(_) => self.refused += 1,
                }
                out.push(result);
            } else if self.line.len() < MAX_LINE {
                self.line.push(b);
            } else {
                self.overflow = true;
            }
        }
        out
    }
}

/// Counts to newtons for each channel: T = (raw - offset) / gain.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub offset: Vec<f64>,
    /// Counts per newton.
    pub gain: Vec<f64>,
}

impl Calibration {
    /// Tensions [N] of a frame; None if the frame has another channel count.
    pub fn tensions(&self, frame: &Frame) -> Option<Vec<f64>> {
        (frame.raw.len() == self.offset.len()).then(|| {
            frame
                .raw
                .iter()
                .zip(self.offset.iter().zip(&self.gain))
                .map(|(&r, (o, g))| (r as f64 - o) / g)
                .collect()
        })
    }

    /// The offsets of a tare: the mean count of each channel, unloaded.
    pub fn tare(frames: &[Frame]) -> Option<Vec<f64>> {
        let n = frames.first()?.raw.len();
        if frames.iter().any(|f| f.raw.len() != n) {
            return None;
        }
        Some(
            (0..n)
                .map(|k| frames.iter().map(|f| f.raw[k] as f64).sum::<f64>() / frames.len() as f64)
                .collect(),
        )
    }

    /// The gain of channel `k` from frames with a known force hung on it.
    pub fn gain(frames: &[Frame], k: usize, offset: f64, force: f64) -> Option<f64> {
        if frames.is_empty() || force <= 0.0 || frames.iter().any(|f| f.raw.len() <= k) {
            return None;
        }
        let mean = frames.iter().map(|f| f.raw[k] as f64).sum::<f64>() / frames.len() as f64;
        let gain = (mean - offset) / force;
        (gain.abs() > 1e-9 && gain.is_finite()).then_some(gain)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_go_through_the_line_and_back() {
        // The CRC-16/CCITT-FALSE check value.
        assert_eq!(crc16(b"123456789"), 0x29B1);
        let f = Frame {
            sequence: 41,
            micros: 123_456,
            raw: vec![-1200, 8_388_606, -8_388_607],
        };
        let line = encode(&f);
        assert!(
            line.starts_with("$TLC,41,123456,3,-1200,8388606,-8388607*"),
            "{line}"
        );
        let mut d = Decoder::default();
        let mut got = d.feed(line.as_bytes());
        assert_eq!(got.pop(), Some(Ok(f)));
    }

    #[test]
    fn garbled_long_and_out_of_range_lines_are_refused_and_gaps_counted() {
        let frame = |seq, raw: Vec<i32>| Frame {
            sequence: seq,
            micros: seq * 12_500,
            raw,
        };
        let good = encode(&frame(1, vec![10, 20]));
        let mut flipped = good.clone().into_bytes();
        flipped[10] ^= 0x01;
        let out_of_range = {
            let body = "TLC,3,0,2,10,9000000";
            format!("${body}*{:04X}\n", crc16(body.as_bytes()))
        };
        let mut d = Decoder::default();
        let mut stream = Vec::new();
        stream.extend_from_slice(good.as_bytes());
        stream.extend_from_slice(&flipped);
        stream.extend_from_slice(out_of_range.as_bytes());
        stream.extend(std::iter::repeat_n(b'x', 300));
        stream.push(b'\n');
        stream.extend_from_slice(encode(&frame(5, vec![1, 2])).as_bytes());
        let got = d.feed(&stream);
        assert!(matches!(got[0], Ok(Frame { sequence: 1, .. })));
        assert!(
            matches!(got[1], Err(Refused::Checksum { .. })),
            "{:?}",
            got[1]
        );
        assert_eq!(
            got[2],
            Err(Refused::Range {
                channel: 1,
                raw: 9_000_000
            })
        );
        assert_eq!(got[3], Err(Refused::TooLong));
        assert!(matches!(got[4], Ok(Frame { sequence: 5, .. })));
        assert_eq!((d.frames, d.refused, d.lost), (2, 3, 3));
        // Saturation is refused; a restarted board is not a loss.
        let saturated = {
            let body = "TLC,6,0,2,10,8388607";
            format!("${body}*{:04X}\n", crc16(body.as_bytes()))
        };
        assert!(matches!(
            d.feed(saturated.as_bytes())[..],
            [Err(Refused::Range { channel: 1, .. })]
        ));
        d.feed(encode(&frame(1, vec![1, 2])).as_bytes());
        assert_eq!((d.frames, d.lost, d.restarts), (3, 3, 1));
    }

    #[test]
    fn tare_and_gain_give_newtons() {
        let at = |raw: Vec<i32>| Frame {
            sequence: 0,
            micros: 0,
            raw,
        };
        let unloaded = [at(vec![100, -50]), at(vec![102, -52])];
        let offset = Calibration::tare(&unloaded).unwrap();
        assert_eq!(offset, vec![101.0, -51.0]);
        // 1 kg on channel 1: 9.80665 N for 21 000 counts.
        let loaded = [at(vec![101, -51 + 21_000])];
        let gain = Calibration::gain(&loaded, 1, offset[1], 9.80665).unwrap();
        let cal = Calibration {
            offset,
            gain: vec![1.0, gain],
        };
        let t = cal.tensions(&loaded[0]).unwrap();
        assert!((t[1] - 9.80665).abs() < 1e-9, "{t:?}");
        assert_eq!(cal.tensions(&at(vec![1])), None);
    }
}
