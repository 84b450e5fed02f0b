//! gyro-capture: records from an attitude instrument on a serial port.

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use clap::{Parser, ValueEnum};
use gyrocal::{Error, Result};
use gyrocal_cli as cli;
use gyrocal_records::wit::{self, Assembler, Decoder, RawRecord};
use gyrocal_records::{Cell, Format, RecordWriter};

/// Record an attitude instrument on a serial port, one record per rate frame.
///
/// `t` is the host clock (Unix epoch seconds) when the bytes arrived, the clock turntable-step
/// logs on, so the two line up; `t_dev` is the device's own time of day when its frames carry
/// it. Protocol `wit`: 11-byte WitMotion frames (0x50 time, 0x51 acceleration, 0x52 rate, 0x53
/// angle, 0x54 field), a record per rate frame with the latest acceleration and field; after
/// garbage it resynchronises on the next intact frame and never records a frame whose checksum
/// failed. Protocol `csv`: the instrument prints text lines `gx,gy,gz[,ax,ay,az[,mx,my,mz]]`.
///
/// Values are the raw words (counts) unless `--scaled` applies the protocol's documented
/// scaling (rate deg/s, acceleration g). `--port` may also be a recorded byte file, or `-` for
/// stdin, which are replayed. Ends at `--duration`, at the end of a replay, or on SIGINT or
/// SIGTERM (exit 0, every record written); a device that vanishes ends it with exit 1 after
/// writing what arrived. A summary (frames, bad checksums, skipped bytes) goes to stderr.
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    long_about,
    after_help = "Example:\n  gyro-capture --port /dev/ttyUSB0 --baud 115200 --protocol wit --duration 600 > static.csv"
)]
struct Cli {
    /// Serial device, a recorded byte file, or `-` for stdin.
    #[arg(long, value_name = "DEV")]
    port: PathBuf,
    /// The serial line's speed in baud (50 to 4,000,000; ignored for a file or stdin).
    #[arg(long, default_value_t = 115_200, value_parser = clap::value_parser!(u32).range(50..=4_000_000))]
    baud: u32,
    #[arg(long, value_enum, default_value_t = Protocol::Wit)]
    protocol: Protocol,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECONDS", value_parser = cli::positive_up_to(1e7))]
    duration: Option<f64>,
    /// Apply the protocol's documented scaling instead of writing raw counts.
    #[arg(long)]
    scaled: bool,
    /// Output format.
    #[arg(long, value_parser = cli::format_parser(), default_value = "csv")]
    output: Format,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Protocol {
    Wit,
    Csv,
}

const COLUMNS: [&str; 12] = [
    "t", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz", "temp", "t_dev",
];

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Where the bytes come from.
enum Source {
    Serial(Box<dyn serialport::SerialPort>),
    Replay(Box<dyn Read>),
}

fn open(args: &Cli) -> Result<Source> {
    let p = &args.port;
    let place = p.display().to_string();
    if p.as_os_str() == "-" {
        return Ok(Source::Replay(Box::new(std::io::stdin())));
    }
    let meta = std::fs::metadata(p).map_err(|e| Error::io(place.clone(), e).into_usage())?;
    if meta.is_file() {
        let f = std::fs::File::open(p).map_err(|e| Error::io(place.clone(), e).into_usage())?;
        return Ok(Source::Replay(Box::new(f)));
    }
    let port = serialport::new(place.clone(), args.baud)
        .timeout(Duration::from_millis(50))
        .open()
        .map_err(|e| Error::usage(place, format!("cannot open the serial port: {e}")))?;
    Ok(Source::Serial(port))
}

fn main() -> ExitCode {
    cli::run("gyro-capture", || {
        let args: Cli = cli::parse()?;
        let stop = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, Arc::clone(&stop))
                .map_err(|e| Error::io("signals", e))?;
        }
        let mut source = open(&args)?;
        let place = args.port.display().to_string();
        // Flushed after each read of the source (below), not after each record: a live
        // port's read returns as soon as bytes arrive, so its records go out as promptly, and
        // a replayed file costs one write for each block read instead of one for each record.
        let mut out = RecordWriter::stdout(args.output, &COLUMNS, false)?;
        let started = Instant::now();
        let mut capture = Capture {
            decoder: Decoder::default(),
            asm: Assembler::default(),
            line: Vec::new(),
            overlong: false,
            records: 0,
            bad_lines: 0,
            scaled: args.scaled,
        };
        let bar = args.duration.and_then(|d| {
            cli::progress_bar(d.ceil() as u64, "gyro-capture {bar:40} {pos}/{len} s")
        });
        // A port delivers a few frames a read; a replayed file is read in blocks.
        let block = match source {
            Source::Replay(_) => 64 * 1024,
            Source::Serial(_) => 4096,
        };
        let mut buf = vec![0u8; block];
        let result: Result<()> = loop {
            if stop.load(Ordering::Relaxed)
                || args
                    .duration
                    .is_some_and(|d| started.elapsed().as_secs_f64() >= d)
            {
                break Ok(());
            }
            let n = match source.read(&mut buf, &place) {
                Ok(Some(0)) => break Ok(()),
                Ok(Some(n)) => n,
                Ok(None) => continue,
                Err(e) => break Err(e),
            };
            let t = now_s();
            if let Err(e) = capture
                .bytes(&buf[..n], args.protocol, t, &mut out)
                .and_then(|()| out.flush())
            {
                break Err(e);
            }
            if let Some(b) = &bar {
                b.set_position(started.elapsed().as_secs());
            }
        };
        // Whatever ended the capture, the records that arrived are written out first.
        let last = capture.finish(args.protocol, now_s(), &mut out);
        let flushed = last.and(out.flush());
        if let Some(b) = bar {
            b.finish_and_clear();
        }
        capture.summarise(args.protocol);
        result?;
        flushed
    })
}

impl Source {
    /// Reads what the source has into BUF: `Some(0)` at the end of a replayed file, `None`
    /// when a port's read timed out or was interrupted (read again); a port that closed or
    /// vanished is an error at PLACE.
    fn read(&mut self, buf: &mut [u8], place: &str) -> Result<Option<usize>> {
        let retry = |e: &std::io::Error| {
            matches!(
                e.kind(),
                std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted
            )
        };
        match self {
            Source::Serial(p) => match p.read(buf) {
                Ok(0) => Err(Error::data(place, "the device closed the port")),
                Ok(n) => Ok(Some(n)),
                Err(e) if retry(&e) => Ok(None),
                Err(e) => Err(Error::data(place, format!("the device vanished: {e}"))),
            },
            Source::Replay(r) => match r.read(buf) {
                Ok(n) => Ok(Some(n)),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => Ok(None),
                Err(e) => Err(Error::io(place, e)),
            },
        }
    }
}

struct Capture {
    decoder: Decoder,
    asm: Assembler,
    line: Vec<u8>,
    /// The line being read has passed the longest line kept; the rest of it is dropped.
    overlong: bool,
    records: u64,
    bad_lines: u64,
    scaled: bool,
}

impl Capture {
    /// The closing note on stderr: what was captured and what was dropped.
    fn summarise(&self, protocol: Protocol) {
        let st = self.decoder.stats();
        match protocol {
            Protocol::Wit => cli::note(format!(
                "{} records; {} frames, {} bad checksums, {} bytes skipped",
                self.records, st.frames, st.bad_checksums, st.skipped_bytes
            )),
            Protocol::Csv => cli::note(format!(
                "{} records; {} lines not understood",
                self.records, self.bad_lines
            )),
        }
    }

    fn bytes(
        &mut self,
        bytes: &[u8],
        protocol: Protocol,
        t: f64,
        out: &mut RecordWriter,
    ) -> Result<()> {
        match protocol {
            Protocol::Wit => {
                let mut recs: Vec<RawRecord> = Vec::new();
                let asm = &mut self.asm;
                self.decoder.push(bytes, |f| recs.extend(asm.frame(f)));
                for r in recs {
                    self.write_wit(&r, t, out)?;
                }
            }
            Protocol::Csv => {
                for &b in bytes {
                    if b == b'\n' {
                        let line = std::mem::take(&mut self.line);
                        if std::mem::take(&mut self.overlong) {
                            self.bad_lines += 1;
                        } else {
                            self.write_csv(&line, t, out)?;
                        }
                    } else if self.line.len() < gyrocal_records::MAX_LINE {
                        self.line.push(b);
                    } else {
                        // A line this long is noise on the wire, not a record: its bytes are
                        // dropped up to the next line end, and it counts as not understood.
                        self.overlong = true;
                        self.line.clear();
                    }
                }
            }
        }
        Ok(())
    }

    /// The end of the input: a last frame or line still held.
    fn finish(&mut self, protocol: Protocol, t: f64, out: &mut RecordWriter) -> Result<()> {
        match protocol {
            Protocol::Wit => {
                let mut recs: Vec<RawRecord> = Vec::new();
                let asm = &mut self.asm;
                self.decoder.finish(|f| recs.extend(asm.frame(f)));
                for r in recs {
                    self.write_wit(&r, t, out)?;
                }
                Ok(())
            }
            Protocol::Csv if self.overlong => {
                self.bad_lines += 1;
                Ok(())
            }
            Protocol::Csv if !self.line.is_empty() => {
                let line = std::mem::take(&mut self.line);
                self.write_csv(&line, t, out)
            }
            Protocol::Csv => Ok(()),
        }
    }

    fn write_wit(&mut self, r: &RawRecord, t: f64, out: &mut RecordWriter) -> Result<()> {
        let rate = |w: i16| {
            if self.scaled {
                wit::rate_dps(w)
            } else {
                f64::from(w)
            }
        };
        let acc = |w: i16| {
            if self.scaled {
                wit::accel_g(w)
            } else {
                f64::from(w)
            }
        };
        let num = |v: Option<f64>| v.map_or(Cell::Missing, Cell::Num);
        let a = r.accel.map(|a| a.map(acc));
        let m = r.mag.map(|m| m.map(f64::from));
        out.write(&[
            Cell::Num(t),
            Cell::Num(rate(r.gyro[0])),
            Cell::Num(rate(r.gyro[1])),
            Cell::Num(rate(r.gyro[2])),
            num(a.map(|a| a[0])),
            num(a.map(|a| a[1])),
            num(a.map(|a| a[2])),
            num(m.map(|m| m[0])),
            num(m.map(|m| m[1])),
            num(m.map(|m| m[2])),
            num(r.temp_c),
            num(r.device_time_s),
        ])?;
        self.records += 1;
        Ok(())
    }

    fn write_csv(&mut self, line: &[u8], t: f64, out: &mut RecordWriter) -> Result<()> {
        let text = String::from_utf8_lossy(line);
        let vals: Option<Vec<f64>> = text
            .trim()
            .split(',')
            .map(|v| v.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect();
        let Some(v) = vals.filter(|v| matches!(v.len(), 3 | 6 | 9)) else {
            // A header, a partial first line, a damaged line: counted, not recorded.
            self.bad_lines += 1;
            return Ok(());
        };
        let get = |i: usize| v.get(i).copied().map_or(Cell::Missing, Cell::Num);
        out.write(&[
            Cell::Num(t),
            get(0),
            get(1),
            get(2),
            get(3),
            get(4),
            get(5),
            get(6),
            get(7),
            get(8),
            Cell::Missing,
            Cell::Missing,
        ])?;
        self.records += 1;
        Ok(())
    }
}
