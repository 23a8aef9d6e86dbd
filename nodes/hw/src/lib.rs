//! taut_hw: the hardware behind a base, as thin adapters over the
//! protocols in `taut_core::hw`:
//! - [`dynamixel`]: the winches on a Protocol 2.0 bus (the `dynamixel2`
//!   crate on a serial port or a U2D2): start-up checks, one sync write of
//!   goal positions and one sync read of present current, velocity and
//!   position per control period, health;
//! - [`loadcell`]: the load cells' line protocol from a microcontroller;
//! - [`emulator`]: both devices' side on a pseudo-terminal, for tests and
//!   rehearsals without hardware ([`pty`]).

pub mod dynamixel;
pub mod emulator;
pub mod loadcell;
pub mod pty;
pub mod winches;
