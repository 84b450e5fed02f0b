//! `gyro-sim serve`: the table and the instrument on two pseudo-terminals, in real time.
//!
//! The physics runs on the simulator's clock, advanced by `speed` times the host's elapsed
//! time; the instrument streams WitMotion frames at `rate_hz` of that clock (so at
//! `rate_hz * speed` frames a second of host time). The table answers the reference protocol
//! of contract section 4 at once. Clocks: gyro-capture stamps samples and turntable-step stamps
//! events with the same host clock, so plateaus and samples line up whatever the speed; a
//! plan's `settle_s` and `dwell_s` are host seconds, `speed` times as long on the table.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use gyrocal::{Error, Result};
use gyrocal_cli as cli;
use gyrocal_records::wit;
use gyrocal_records::{Cell, Format, RecordWriter};
use gyrocal_sim::rig::Rig;
use gyrocal_sim::{Command, SimConfig};
use rand::{Rng, SeedableRng};
use serialport::{SerialPort, TTYPort};

/// A probability, in [0, 1].
fn probability(s: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
        _ => Err(format!("must be a probability in [0, 1], not {s:?}")),
    }
}

/// Faults on demand.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Faults {
    /// Random garbage bytes inserted into the instrument's stream, per second of host time.
    #[arg(long, default_value_t = 0.0, value_parser = cli::within(0.0, 1e6))]
    pub garbage_per_s: f64,
    /// Probability that a byte of the instrument's stream has one bit flipped.
    #[arg(long, default_value_t = 0.0, value_parser = probability)]
    pub flip_prob: f64,
    /// Probability that a byte of the instrument's stream is dropped.
    #[arg(long, default_value_t = 0.0, value_parser = probability)]
    pub drop_prob: f64,
    /// The table stops answering after this many commands (it still logs them).
    #[arg(long)]
    pub silent_after: Option<u64>,
    /// The instrument's port closes after this many host seconds (a pulled cable).
    #[arg(long, value_parser = cli::within(0.0, 86400.0))]
    pub close_after_s: Option<f64>,
    /// Axis 1 reports FAULT after this many host seconds.
    #[arg(long, value_parser = cli::within(0.0, 86400.0))]
    pub fault_after_s: Option<f64>,
}

#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// Simulator configuration (TOML): the instrument's errors and the table's limits.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Create this symlink to the table's port.
    #[arg(long, value_name = "PATH")]
    pub table_link: Option<PathBuf>,
    /// Create this symlink to the instrument's port.
    #[arg(long, value_name = "PATH")]
    pub imu_link: Option<PathBuf>,
    /// Log every command the table receives, with host times (NDJSON).
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
    /// Simulated seconds per host second (up to 1000).
    #[arg(long, default_value_t = 1.0, value_parser = cli::positive_up_to(1000.0))]
    pub speed: f64,
    /// Stop after this many host seconds (else at SIGINT or SIGTERM).
    #[arg(long, value_name = "SECONDS", value_parser = cli::positive_up_to(gyrocal::plan::MAX_PLAN_S))]
    pub duration: Option<f64>,
    /// Write the truth of every sample (CSV: host time `t`, simulator time `t_sim`, true body
    /// rate in deg/s, attitude quaternion).
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
    /// Write every frame the instrument sent and what the faults did to it (CSV: `kind`, the
    /// four words `w0..w3`, the checksum `sum`, `status` `intact`, `damaged` or `lost` (not
    /// written: the port was closed or full), `garbage_before`, 1 when garbage went onto the
    /// line just before it, and `t_sent`, the host time (Unix seconds) just after the port took
    /// the frame's batch). For tests that check a capture frame by frame and time it.
    #[arg(long, value_name = "FILE")]
    pub frame_log: Option<PathBuf>,
    #[command(flatten)]
    pub faults: Faults,
}

/// The instrument loop's period, host seconds: frames go out in batches this often.
const LOOP_S: f64 = 0.002;

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn pty(link: Option<&Path>, what: &str) -> Result<(TTYPort, String)> {
    let (master, slave) = TTYPort::pair()
        .map_err(|e| Error::data(what, format!("cannot open a pseudo-terminal: {e}")))?;
    // The slave end is the client's: close ours (it holds a lock the client's open would
    // meet). The terminal lives as long as the master end is open.
    let name = slave
        .name()
        .ok_or_else(|| Error::data(what, "the pseudo-terminal has no name"))?;
    drop(slave);
    if let Some(l) = link {
        let _ = std::fs::remove_file(l);
        std::os::unix::fs::symlink(&name, l)
            .map_err(|e| Error::io(l.display().to_string(), e).into_usage())?;
    }
    Ok((master, name))
}

pub fn serve(args: ServeArgs) -> Result<()> {
    let cfg = SimConfig::load(&args.config)?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).map_err(|e| Error::io("signals", e))?;
    }
    let (mut table_port, table_name) = pty(args.table_link.as_deref(), "table")?;
    let (mut imu_port, imu_name) = pty(args.imu_link.as_deref(), "instrument")?;
    gyrocal_cli::note(format!("table on {table_name}, instrument on {imu_name}"));
    let rig = Arc::new(Mutex::new(Rig::new(&cfg)?));
    let log: Option<Arc<Mutex<std::fs::File>>> = match &args.log {
        Some(p) => Some(Arc::new(Mutex::new(
            std::fs::File::create(p)
                .map_err(|e| Error::io(p.display().to_string(), e).into_usage())?,
        ))),
        None => None,
    };

    // The table's protocol, on its own thread.
    let table_rig = Arc::clone(&rig);
    let table_stop = Arc::clone(&stop);
    let silent_after = args.faults.silent_after;
    let table = std::thread::spawn(move || {
        let _ = table_port.set_timeout(Duration::from_millis(20));
        let mut line = Vec::new();
        let mut buf = [0u8; 256];
        let mut count = 0u64;
        while !table_stop.load(Ordering::Relaxed) {
            let n = match table_port.read(&mut buf) {
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => continue,
                Err(_) => {
                    std::thread::sleep(Duration::from_millis(20));
                    continue;
                }
            };
            for &b in &buf[..n] {
                if b != b'\n' {
                    line.push(b);
                    continue;
                }
                let cmd = String::from_utf8_lossy(&line).trim().to_string();
                line.clear();
                count += 1;
                let silent = silent_after.is_some_and(|s| count > s);
                let reply = answer(&cmd, &table_rig);
                if let Some(log) = &log
                    && let Ok(mut f) = log.lock()
                {
                    let entry = serde_json::json!({"t": now_s(), "cmd": cmd, "reply": if silent { None } else { Some(&reply) }});
                    let _ = writeln!(f, "{entry}");
                }
                if !silent {
                    let _ = table_port.write_all(format!("{reply}\n").as_bytes());
                }
            }
        }
    });

    // The instrument: frames at the simulator's rate, written as the host clock allows.
    let _ = imu_port.set_timeout(Duration::from_millis(2));
    let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(cfg.seed ^ 0x5eed);
    let started = Instant::now();
    let dt = 1.0 / cfg.rate_hz;
    let mut sim_t = 0.0;
    let mut imu_open = Some(imu_port);
    let mut out = Vec::with_capacity(4096);
    let mut ticks: u64 = 0;
    let mut frame_log = match &args.frame_log {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p)
                .map_err(|e| Error::io(p.display().to_string(), e).into_usage())?,
        )),
        None => None,
    };
    if let Some(w) = frame_log.as_mut() {
        writeln!(w, "kind,w0,w1,w2,w3,sum,status,garbage_before,t_sent")
            .map_err(|e| Error::io("--frame-log", e))?;
    }
    let mut garbage_carry = false;
    let mut truth = match &args.truth {
        Some(p) => {
            let f = std::fs::File::create(p)
                .map_err(|e| Error::io(p.display().to_string(), e).into_usage())?;
            let cols = ["t", "t_sim", "wx", "wy", "wz", "q0", "q1", "q2", "q3"];
            Some(RecordWriter::new(
                Format::Csv,
                &cols,
                Box::new(std::io::BufWriter::new(f)),
                false,
            )?)
        }
        None => None,
    };
    while !stop.load(Ordering::Relaxed) {
        let host = started.elapsed().as_secs_f64();
        if args.duration.is_some_and(|d| host >= d) {
            break;
        }
        if args.faults.close_after_s.is_some_and(|c| host >= c) {
            // Pulled cable: the master end closed, the client's reads fail.
            imu_open = None;
        }
        if let (Some(f), Ok(mut r)) = (args.faults.fault_after_s, rig.lock())
            && host >= f
        {
            r.table.axes[0].fault = true;
        }
        let due = host * args.speed;
        out.clear();
        if let Ok(mut r) = rig.lock() {
            while sim_t + dt <= due {
                let s = r.tick();
                sim_t += dt;
                ticks += 1;
                if let Some(w) = truth.as_mut() {
                    let q = s.attitude.quaternion();
                    let host_t = now_s();
                    w.write(
                        &[
                            host_t,
                            s.t,
                            s.rate_dps.x,
                            s.rate_dps.y,
                            s.rate_dps.z,
                            q.w,
                            q.i,
                            q.j,
                            q.k,
                        ]
                        .map(Cell::Num),
                    )?;
                }
                let x = &s.sample;
                if ticks.is_multiple_of(10) {
                    out.extend_from_slice(&wit::encode_time((r.now()).rem_euclid(86_400.0)));
                }
                let acc = x
                    .accel_g
                    .map(|a| wit::word(a / wit::ACCEL_FULL_SCALE_G * 32768.0));
                let temp = wit::word(x.temp_c * 100.0);
                out.extend_from_slice(&wit::encode(wit::ACCEL, [acc[0], acc[1], acc[2], temp]));
                // Field in units of 0.01 uT.
                let mag = x.mag_ut.map(|m| wit::word(m * 100.0));
                out.extend_from_slice(&wit::encode(wit::MAG, [mag[0], mag[1], mag[2], 0]));
                let g = x.gyro.map(wit::word);
                out.extend_from_slice(&wit::encode(wit::RATE, [g[0], g[1], g[2], temp]));
            }
        }
        let mut d = damage(&out, &args.faults, LOOP_S, &mut rng);
        // Nobody reading, a full or a closed port: the bytes are lost, as on a real UART.
        let written = match imu_open.as_mut() {
            Some(port) if !d.bytes.is_empty() => write_some(port, &d.bytes),
            _ => 0,
        };
        if let Some(w) = frame_log.as_mut() {
            if out.is_empty() {
                garbage_carry |= d.garbage_at_end;
            } else {
                d.garbage_before[0] |= garbage_carry;
                garbage_carry = d.garbage_at_end;
            }
            log_frames(w, &out, &mut d, written, now_s())
                .map_err(|e| Error::io("--frame-log", e))?;
        }
        std::thread::sleep(Duration::from_secs_f64(LOOP_S));
    }
    stop.store(true, Ordering::Relaxed);
    let _ = table.join();
    if let Some(w) = truth.as_mut() {
        w.flush()?;
    }
    if let Some(w) = frame_log.as_mut() {
        w.flush().map_err(|e| Error::io("--frame-log", e))?;
    }
    for l in [&args.table_link, &args.imu_link].into_iter().flatten() {
        let _ = std::fs::remove_file(l);
    }
    Ok(())
}

/// A batch of frames after the byte faults, and what became of each frame.
struct Damaged {
    bytes: Vec<u8>,
    /// For each byte of `bytes`, the frame it belongs to (`None`: garbage).
    owner: Vec<Option<usize>>,
    /// Per frame: no byte of it dropped, flipped or split by garbage.
    intact: Vec<bool>,
    /// Per frame: garbage went onto the line just before it.
    garbage_before: Vec<bool>,
    /// Garbage after the batch's last frame (so before the next batch's first).
    garbage_at_end: bool,
}

/// Applies the byte faults to a batch of whole frames.
fn damage(frames: &[u8], f: &Faults, host_s: f64, rng: &mut impl Rng) -> Damaged {
    let n = frames.len() / wit::FRAME_LEN;
    let mut d = Damaged {
        bytes: Vec::with_capacity(frames.len() + 16),
        owner: Vec::with_capacity(frames.len() + 16),
        intact: vec![true; n.max(1)],
        garbage_before: vec![false; n.max(1)],
        garbage_at_end: false,
    };
    for (i, &b) in frames.iter().enumerate() {
        let k = i / wit::FRAME_LEN;
        if f.drop_prob > 0.0 && rng.random_bool(f.drop_prob.min(1.0)) {
            d.intact[k] = false;
            continue;
        }
        let mut b = b;
        if f.flip_prob > 0.0 && rng.random_bool(f.flip_prob.min(1.0)) {
            b ^= 1 << rng.random_range(0..8);
            d.intact[k] = false;
        }
        d.bytes.push(b);
        d.owner.push(Some(k));
    }
    if f.garbage_per_s > 0.0 && rng.random_bool((f.garbage_per_s * host_s).min(1.0)) {
        let at = rng.random_range(0..=d.bytes.len());
        let len = rng.random_range(1..16);
        let junk: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        match d.owner.get(at).copied().flatten() {
            None => d.garbage_at_end = true,
            // At the first byte of a frame: between frames.
            Some(k) if at == 0 || d.owner[at - 1] != Some(k) => d.garbage_before[k] = true,
            Some(k) => d.intact[k] = false,
        }
        d.bytes.splice(at..at, junk);
        d.owner.splice(at..at, std::iter::repeat_n(None, len));
    }
    d
}

/// Writes as much of `bytes` as the port takes; the count written.
fn write_some(port: &mut TTYPort, bytes: &[u8]) -> usize {
    let mut done = 0;
    while done < bytes.len() {
        match port.write(&bytes[done..]) {
            Ok(0) | Err(_) => break,
            Ok(k) => done += k,
        }
    }
    done
}

/// One line per frame of the batch; a frame cut by a short write is damaged, one after it lost.
fn log_frames(
    w: &mut impl Write,
    frames: &[u8],
    d: &mut Damaged,
    written: usize,
    t_sent: f64,
) -> std::io::Result<()> {
    // Per frame: its bytes that survived the faults, and those of them the port took.
    let mut kept = vec![0usize; d.intact.len()];
    let mut delivered = vec![0usize; d.intact.len()];
    for (i, o) in d.owner.iter().enumerate() {
        if let Some(k) = *o {
            kept[k] += 1;
            if i < written {
                delivered[k] += 1;
            }
        }
    }
    for (k, f) in frames.chunks_exact(wit::FRAME_LEN).enumerate() {
        let status = if delivered[k] == 0 && kept[k] > 0 {
            "lost"
        } else if d.intact[k] && delivered[k] == kept[k] {
            "intact"
        } else {
            "damaged"
        };
        let word = |i: usize| i16::from_le_bytes([f[2 + 2 * i], f[3 + 2 * i]]);
        writeln!(
            w,
            "{},{},{},{},{},{},{status},{},{t_sent}",
            f[1],
            word(0),
            word(1),
            word(2),
            word(3),
            f[10],
            u8::from(d.garbage_before[k])
        )?;
    }
    Ok(())
}

/// The reference protocol (contract section 4).
fn answer(cmd: &str, rig: &Mutex<Rig>) -> String {
    let Ok(mut r) = rig.lock() else {
        return "ERR internal".into();
    };
    let words: Vec<&str> = cmd.split_whitespace().collect();
    let axis = |w: Option<&&str>| {
        w.and_then(|a| a.parse::<u8>().ok())
            .filter(|a| matches!(a, 1 | 2))
    };
    let num = |w: Option<&&str>| {
        w.and_then(|v| v.parse::<f64>().ok())
            .filter(|v| v.is_finite())
    };
    match words.first().copied() {
        Some("ID") => "ID gyrocal-sim-table 1.0".into(),
        Some("STOP") => {
            r.table.stop_all();
            "OK".into()
        }
        Some("RATE") => match (axis(words.get(1)), num(words.get(2))) {
            (Some(a), Some(v)) if v.abs() <= 1000.0 => {
                r.table.command(a, Command::Rate(v));
                "OK".into()
            }
            _ => "ERR usage: RATE <1|2> <deg/s>".into(),
        },
        Some("POS") => match (axis(words.get(1)), num(words.get(2))) {
            (Some(a), Some(v)) => {
                r.table.command(a, Command::Position(v));
                "OK".into()
            }
            _ => "ERR usage: POS <1|2> <deg>".into(),
        },
        Some("STATUS") => match axis(words.get(1)) {
            Some(a) => r.table.status_line(a),
            None => "ERR usage: STATUS <1|2>".into(),
        },
        _ => format!("ERR unknown command {cmd:?}"),
    }
}
