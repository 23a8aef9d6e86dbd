//! Space on the terminal pauses and resumes `taut bag play`, as in
//! `ros2 bag play`. The terminal is put in non-canonical mode (keys come
//! one by one, not echoed) while playing and restored after.

use std::io::{IsTerminal, Read};
use std::sync::Arc;

use rustix::termios::{
    LocalModes, OptionalActions, SpecialCodeIndex, Termios, tcgetattr, tcsetattr,
};
use taut_bag::play::PlayControl;

/// Restores the terminal's mode when dropped.
pub struct RawTerminal {
    saved: Termios,
}

impl Drop for RawTerminal {
    fn drop(&mut self) {
        let _ = tcsetattr(std::io::stdin(), OptionalActions::Now, &self.saved);
    }
}

/// Where stdin is a terminal: a thread reads keys and space toggles the
/// pause. None otherwise (a script's stdin is left alone).
pub fn space_toggles_pause(control: Arc<PlayControl>) -> Option<RawTerminal> {
    let stdin = std::io::stdin();
    if !stdin.is_terminal() {
        return None;
    }
    let saved = tcgetattr(&stdin).ok()?;
    let mut mode = saved.clone();
    mode.local_modes &= !(LocalModes::ICANON | LocalModes::ECHO);
    mode.special_codes[SpecialCodeIndex::VMIN] = 1;
    mode.special_codes[SpecialCodeIndex::VTIME] = 0;
    tcsetattr(&stdin, OptionalActions::Now, &mode).ok()?;
    std::thread::spawn(move || {
        let mut key = [0u8; 1];
        let mut stdin = std::io::stdin();
        while let Ok(1) = stdin.read(&mut key) {
            if key[0] == b' ' {
                control.toggle_pause();
            }
        }
    });
    Some(RawTerminal { saved })
}
