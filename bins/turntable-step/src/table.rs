//! The table backends behind one interface.

use std::io::{BufRead, Write};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use gyrocal::{Error, Result};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    Stopped,
    Moving,
    Stable,
    Fault,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Status {
    pub rate_dps: f64,
    pub angle_deg: f64,
    pub state: State,
}

pub trait Table {
    /// Checks the table is there (the reference protocol's ID).
    fn hello(&mut self) -> Result<()>;
    fn rate(&mut self, axis: u8, dps: f64) -> Result<()>;
    fn position(&mut self, axis: u8, deg: f64) -> Result<()>;
    fn stop(&mut self) -> Result<()>;
    fn status(&mut self, axis: u8) -> Result<Status>;
    /// Both axes' angles, degrees, if the table reports them (for the event log).
    fn angles(&mut self) -> Result<Option<[f64; 2]>> {
        Ok(Some([self.status(1)?.angle_deg, self.status(2)?.angle_deg]))
    }
}

/// The reference ASCII protocol (contract section 4) on a serial port.
pub struct Ascii {
    port: Box<dyn serialport::SerialPort>,
    place: String,
    timeout: Duration,
    retries: u32,
    pending: Vec<u8>,
    /// Set by SIGINT/SIGTERM: a wait for an answer gives up at once, so that STOP goes out.
    interrupt: Arc<AtomicBool>,
}

impl Ascii {
    pub fn open(
        path: &Path,
        baud: u32,
        timeout: Duration,
        retries: u32,
        interrupt: Arc<AtomicBool>,
    ) -> Result<Self> {
        let place = path.display().to_string();
        let port = serialport::new(place.clone(), baud)
            .timeout(Duration::from_millis(20))
            .open()
            .map_err(|e| Error::usage(&place, format!("cannot open the serial port: {e}")))?;
        Ok(Ascii {
            port,
            place,
            timeout,
            retries: retries.max(1),
            pending: Vec::new(),
            interrupt,
        })
    }

    /// Sends a line and returns the answer; no answer within the timeout is retried, then an
    /// error. Garbage lines before the answer are skipped.
    fn ask(&mut self, cmd: &str, expect: &str) -> Result<String> {
        for _ in 0..self.retries {
            self.pending.clear();
            let _ = self.port.clear(serialport::ClearBuffer::Input);
            self.port
                .write_all(format!("{cmd}\n").as_bytes())
                .map_err(|e| Error::data(&self.place, format!("cannot send {cmd:?}: {e}")))?;
            let deadline = Instant::now() + self.timeout;
            let mut buf = [0u8; 128];
            while Instant::now() < deadline {
                // The STOP that follows an interruption must not wait for this answer; STOP
                // itself is still waited for (the flag is read only for other commands).
                if cmd != "STOP" && self.interrupt.load(Ordering::Relaxed) {
                    return Err(Error::data("signal", "interrupted"));
                }
                match self.port.read(&mut buf) {
                    Ok(n) => self.pending.extend_from_slice(&buf[..n]),
                    Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                    Err(e) => {
                        return Err(Error::data(&self.place, format!("the port failed: {e}")));
                    }
                }
                while let Some(nl) = self.pending.iter().position(|&b| b == b'\n') {
                    let line: Vec<u8> = self.pending.drain(..=nl).collect();
                    let line = String::from_utf8_lossy(&line).trim().to_string();
                    if line.starts_with("ERR") {
                        return Err(Error::data(
                            &self.place,
                            format!("the table refused {cmd:?}: {line}"),
                        ));
                    }
                    if line.starts_with(expect) {
                        return Ok(line);
                    }
                }
            }
        }
        Err(Error::data(
            &self.place,
            format!(
                "the table did not answer {cmd:?} ({} tries of {:?})",
                self.retries, self.timeout
            ),
        ))
    }
}

impl Table for Ascii {
    fn hello(&mut self) -> Result<()> {
        self.ask("ID", "ID").map(|_| ())
    }

    fn rate(&mut self, axis: u8, dps: f64) -> Result<()> {
        self.ask(&format!("RATE {axis} {dps}"), "OK").map(|_| ())
    }

    fn position(&mut self, axis: u8, deg: f64) -> Result<()> {
        self.ask(&format!("POS {axis} {deg}"), "OK").map(|_| ())
    }

    fn stop(&mut self) -> Result<()> {
        self.ask("STOP", "OK").map(|_| ())
    }

    fn status(&mut self, axis: u8) -> Result<Status> {
        let line = self.ask(&format!("STATUS {axis}"), &format!("STATUS {axis} "))?;
        let w: Vec<&str> = line.split_whitespace().collect();
        let bad = || Error::data(&self.place, format!("not a STATUS answer: {line:?}"));
        if w.len() != 5 {
            return Err(bad());
        }
        let rate_dps = w[2].parse::<f64>().map_err(|_| bad())?;
        let angle_deg = w[3].parse::<f64>().map_err(|_| bad())?;
        let state = match w[4] {
            "STOPPED" => State::Stopped,
            "MOVING" => State::Moving,
            "STABLE" => State::Stable,
            "FAULT" => State::Fault,
            _ => return Err(bad()),
        };
        Ok(Status {
            rate_dps,
            angle_deg,
            state,
        })
    }
}

/// A table with only a front panel: the operator is told what to set and confirms with Enter.
pub struct Manual {
    tty: std::io::BufReader<std::fs::File>,
    last: [(f64, State); 2],
}

impl Manual {
    pub fn new() -> Result<Self> {
        let f = std::fs::File::open("/dev/tty").map_err(|e| {
            Error::usage(
                "/dev/tty",
                format!("the manual backend needs a terminal: {e}"),
            )
        })?;
        Ok(Manual {
            tty: std::io::BufReader::new(f),
            last: [(0.0, State::Stopped); 2],
        })
    }

    fn confirm(&mut self, what: &str) -> Result<()> {
        eprint!("turntable-step: {what}, then press Enter ");
        let mut line = String::new();
        self.tty
            .read_line(&mut line)
            .map_err(|e| Error::io("/dev/tty", e))?;
        Ok(())
    }
}

impl Table for Manual {
    /// An operator's table reports no angles.
    fn angles(&mut self) -> Result<Option<[f64; 2]>> {
        Ok(None)
    }

    fn hello(&mut self) -> Result<()> {
        self.confirm("make sure the table is at rest and both axes at 0 deg")
    }
    fn rate(&mut self, axis: u8, dps: f64) -> Result<()> {
        self.confirm(&format!(
            "set axis {axis} to {dps} deg/s and wait until it is steady"
        ))?;
        self.last[usize::from(axis - 1) % 2] = (dps, State::Stable);
        Ok(())
    }
    fn position(&mut self, axis: u8, deg: f64) -> Result<()> {
        self.confirm(&format!("move axis {axis} to {deg} deg and hold it"))?;
        self.last[usize::from(axis - 1) % 2] = (0.0, State::Stable);
        Ok(())
    }
    fn stop(&mut self) -> Result<()> {
        self.last = [(0.0, State::Stopped); 2];
        self.confirm("stop both axes")
    }
    fn status(&mut self, axis: u8) -> Result<Status> {
        let (rate_dps, state) = self.last[usize::from(axis.saturating_sub(1)) % 2];
        Ok(Status {
            rate_dps,
            angle_deg: 0.0,
            state,
        })
    }
}
