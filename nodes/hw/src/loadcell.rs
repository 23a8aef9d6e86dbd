//! The load cells' serial line on the host: reads what the board sends,
//! keeps the latest good frame, and turns its counts into newtons with the
//! tare and gain of `loadcell.offset` / `loadcell.gain`.

use std::path::Path;
use std::time::{Duration, Instant};

use serial2::SerialPort;
use taut_core::hw::loadcell::{Calibration, Decoder, Frame, Refused};
use taut_core::time::{Span, Stamp};

pub struct LoadCells {
    port: SerialPort,
    decoder: Decoder,
    /// The latest good frame and when it came (the caller's clock).
    pub latest: Option<(Frame, Stamp)>,
    /// The latest refusal, for a diagnostic.
    pub last_refusal: Option<Refused>,
}

impl LoadCells {
    pub fn open(path: &Path, baud: u32) -> std::io::Result<Self> {
        let mut port = SerialPort::open(path, baud)?;
        port.set_read_timeout(Duration::from_millis(0))?;
        Ok(Self {
            port,
            decoder: Decoder::default(),
            latest: None,
            last_refusal: None,
        })
    }

    /// Reads what has come (never blocks long) at `now`; returns whether
    /// a new frame came.
    pub fn poll(&mut self, now: Stamp) -> std::io::Result<bool> {
        let mut buf = [0u8; 1024];
        let mut fresh = false;
        loop {
            match self.port.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    for r in self.decoder.feed(&buf[..n]) {
                        match r {
                            Ok(f) => {
                                self.latest = Some((f, now));
                                fresh = true;
                            }
                            Err(why) => self.last_refusal = Some(why),
                        }
                    }
                    if n < buf.len() {
                        break;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => break,
                // A signal (Ctrl-C's) is no lost line: read again.
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(e),
            }
        }
        Ok(fresh)
    }

    pub fn stats(&self) -> (u64, u64, u64) {
        (self.decoder.frames, self.decoder.refused, self.decoder.lost)
    }

    /// The latest tensions [N] if no older than `max_age` at `now`.
    pub fn tensions(&self, cal: &Calibration, max_age: Span, now: Stamp) -> Option<Vec<f64>> {
        let (f, at) = self.latest.as_ref()?;
        (now - *at <= max_age).then(|| cal.tensions(f)).flatten()
    }

    /// Frames for `duration` (tare and calibration).
    pub fn collect(&mut self, duration: Duration) -> std::io::Result<Vec<Frame>> {
        // A command's helper (tare, calibration): the wall clock is its own.
        let start = Instant::now();
        let mut frames = Vec::new();
        while start.elapsed() < duration {
            if self.poll(Stamp::ZERO + Span::from_nanos(start.elapsed().as_nanos() as i64))? {
                frames.push(self.latest.as_ref().expect("a frame").0.clone());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(frames)
    }
}
