//! A pseudo-terminal for an emulated device: the emulator holds the master
//! side, a client opens the slave's path (or a stable symlink to it) as a
//! serial port. Raw mode, as a serial line; the emulator keeps a slave open
//! itself so that its reads survive a client that comes and goes.

use std::os::fd::{AsFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::time::Duration;

use rustix::event::{PollFd, PollFlags, Timespec, poll};
use rustix::fs::{Mode, OFlags, open};
use rustix::pty::{OpenptFlags, grantpt, openpt, ptsname, unlockpt};
use rustix::termios::{OptionalActions, tcgetattr, tcsetattr};

pub struct Pty {
    master: OwnedFd,
    _slave: OwnedFd,
    /// The slave's path (/dev/pts/N).
    pub path: PathBuf,
    /// The symlink to it, if one was asked for (removed on drop).
    pub link: Option<PathBuf>,
}

impl Pty {
    pub fn open(link: Option<&Path>) -> std::io::Result<Self> {
        let master = openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY)?;
        grantpt(&master)?;
        unlockpt(&master)?;
        let name = ptsname(&master, Vec::new())?;
        let path = PathBuf::from(name.to_string_lossy().into_owned());
        let slave = open(&path, OFlags::RDWR | OFlags::NOCTTY, Mode::empty())?;
        let mut t = tcgetattr(&slave)?;
        t.make_raw();
        tcsetattr(&slave, OptionalActions::Now, &t)?;
        let link = match link {
            Some(l) => {
                let _ = std::fs::remove_file(l);
                std::os::unix::fs::symlink(&path, l)?;
                Some(l.to_path_buf())
            }
            None => None,
        };
        Ok(Self {
            master,
            _slave: slave,
            path,
            link,
        })
    }

    /// Bytes from the client, waiting at most `timeout` (empty: none came).
    pub fn read(&self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        let mut fds = [PollFd::new(&self.master, PollFlags::IN)];
        let t = Timespec {
            tv_sec: timeout.as_secs() as _,
            tv_nsec: timeout.subsec_nanos() as _,
        };
        match poll(&mut fds, Some(&t)) {
            Ok(0) | Err(rustix::io::Errno::INTR) => return Ok(0),
            Ok(_) => {}
            Err(e) => return Err(e.into()),
        }
        match rustix::io::read(&self.master, buf) {
            Ok(n) => Ok(n),
            // No client at the moment.
            Err(rustix::io::Errno::IO | rustix::io::Errno::AGAIN | rustix::io::Errno::INTR) => {
                Ok(0)
            }
            Err(e) => Err(e.into()),
        }
    }

    pub fn write(&self, mut bytes: &[u8]) -> std::io::Result<()> {
        while !bytes.is_empty() {
            match rustix::io::write(self.master.as_fd(), bytes) {
                Ok(n) => bytes = &bytes[n..],
                Err(rustix::io::Errno::INTR) => {}
                Err(e) => return Err(e.into()),
            }
        }
        Ok(())
    }
}

impl Drop for Pty {
    fn drop(&mut self) {
        if let Some(l) = &self.link {
            let _ = std::fs::remove_file(l);
        }
    }
}
