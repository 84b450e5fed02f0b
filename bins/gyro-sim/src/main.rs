//! gyro-sim: the simulated turntable and attitude instrument.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod serve;

use clap::{Parser, Subcommand};
use gyrocal::{Error, Result};
use gyrocal_cli as cli;
use gyrocal_records::{Cell, Format, RecordWriter};
use gyrocal_sim::SimConfig;
use gyrocal_sim::rig::{self, TruthSample};

mod ulog;

/// The lab in simulation: a dual-axis turntable carrying an attitude instrument.
///
/// `record` runs a whole rate test in-process, faster than real time, on one simulated clock
/// (host epoch seconds from the config's `start_epoch_s`), and writes a run folder:
/// `raw.csv` (what gyro-capture would record), `events.ndjson` (what turntable-step would log)
/// and `truth.csv` (the true body rate in deg/s, and the true attitude as a quaternion and as
/// eq. (8)'s Euler angles). `static` writes a recording at rest on stdout (over a temperature
/// ramp when the config's temperature drifts). `handheld` writes a multi-position session. The model and its configuration are described in lib/sim/src/lib.rs and
/// testdata/sim/paper.toml.
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    long_about,
    after_help = "Examples:\n  gyro-sim record --config testdata/sim/paper.toml --plan testdata/sim/table1-plan.toml --out run/\n  gyro-sim handheld --config testdata/sim/handheld.toml --out session/\n  gyro-sim static --config testdata/sim/thermal.toml --duration 7200 > ramp.csv"
)]
struct Cli {
    #[command(subcommand)]
    mode: Mode,
}

#[derive(Debug, Subcommand)]
enum Mode {
    /// The table and the instrument on two pseudo-terminals, in real time (or `--speed` times
    /// faster): the table speaks the reference protocol, the instrument streams WitMotion frames.
    #[command(
        after_help = "Example:\n  gyro-sim serve --config testdata/sim/paper.toml --speed 10 --table-link table.port --imu-link imu.port --log commands.ndjson"
    )]
    Serve(serve::ServeArgs),
    /// Run a plan and write raw.csv, events.ndjson and truth.csv into a folder.
    #[command(
        after_help = "Example:\n  gyro-sim record --config testdata/sim/paper.toml --plan testdata/sim/table1-plan.toml --out run"
    )]
    Record {
        /// Simulator configuration (TOML).
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// Turntable plan (TOML, contract section 5).
        #[arg(long, value_name = "FILE")]
        plan: PathBuf,
        /// The run folder (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Seconds at rest before the first and after the last plateau.
        #[arg(long, value_name = "SECONDS", alias = "rest-s", default_value_t = 10.0, value_parser = rest_seconds)]
        idle_s: f64,
    },
    /// A hand-held multi-position session (gyro-fitk multi-position's input): a first rest,
    /// then rests in random orientations joined by turns about random axes. Writes raw.csv and
    /// truth.json (the instrument's gyro and accelerometer models and the rests' spans) into
    /// a folder.
    #[command(
        after_help = "Example:\n  gyro-sim handheld --config testdata/sim/handheld.toml --turns 30 --out session"
    )]
    Handheld {
        /// Simulator configuration (TOML), with the hand-held session's instrument.
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// The session folder (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Turns between rests (the session has one rest more).
        #[arg(long, value_name = "N", default_value_t = 24, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        turns: u32,
        /// The first rest, seconds.
        #[arg(long, value_name = "SECONDS", default_value_t = 35.0, value_parser = rest_seconds)]
        first_rest_s: f64,
        /// Each later rest, seconds.
        #[arg(long, value_name = "SECONDS", default_value_t = 3.0, value_parser = rest_seconds)]
        rest_s: f64,
        /// Each turn, seconds.
        #[arg(long, value_name = "SECONDS", default_value_t = 1.5, value_parser = rest_seconds)]
        turn_s: f64,
        /// Seed of the turns (the noise has the config's seed).
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Write a recording of the instrument at rest on stdout.
    #[command(
        after_help = "Example:\n  gyro-sim static --config testdata/sim/thermal.toml --duration 7200 > ramp.csv"
    )]
    Static {
        /// Simulator configuration (TOML); a `[temperature]` table makes it a temperature ramp.
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// Length of the recording, seconds of the instrument's clock.
        #[arg(long, value_name = "SECONDS", alias = "seconds", value_parser = recording_seconds)]
        duration: f64,
        /// Output format.
        #[arg(long, value_parser = cli::format_parser(), default_value = "csv")]
        output: Format,
        /// Override the config's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Also write the recording as a PX4 ULog (sensor_gyro, sensor_accel, sensor_baro in
        /// PX4's units, the gyro taken as deg/s and the accelerometer as g), as PX4 logs a
        /// thermal calibration.
        #[arg(long, value_name = "FILE")]
        ulog: Option<PathBuf>,
    },
}

const RAW: [&str; 11] = [
    "t", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz", "temp",
];
const TRUTH: [&str; 11] = [
    "t", "wx", "wy", "wz", "q0", "q1", "q2", "q3", "pitch", "roll", "heading",
];

fn raw_cells(s: &TruthSample) -> [Cell<'static>; 11] {
    let x = &s.sample;
    [
        Cell::Num(s.t),
        Cell::Num(x.gyro[0]),
        Cell::Num(x.gyro[1]),
        Cell::Num(x.gyro[2]),
        Cell::Num(x.accel_g[0]),
        Cell::Num(x.accel_g[1]),
        Cell::Num(x.accel_g[2]),
        Cell::Num(x.mag_ut[0]),
        Cell::Num(x.mag_ut[1]),
        Cell::Num(x.mag_ut[2]),
        Cell::Num(x.temp_c),
    ]
}

fn create(path: PathBuf) -> Result<Box<dyn Write + Send>> {
    let f =
        File::create(&path).map_err(|e| Error::io(path.display().to_string(), e).into_usage())?;
    Ok(Box::new(BufWriter::new(f)))
}

/// The rest before and after a plan: as long as a plan's hold may be (a day, `plan::MAX_HOLD_S`).
fn rest_seconds(s: &str) -> std::result::Result<f64, String> {
    at_most(cli::non_negative(s)?, gyrocal::plan::MAX_HOLD_S, "a day", s)
}

/// A static recording's length: positive and at most a plan's whole length (a week,
/// `plan::MAX_PLAN_S`), so that a typo cannot fill the disk.
fn recording_seconds(s: &str) -> std::result::Result<f64, String> {
    at_most(cli::positive(s)?, gyrocal::plan::MAX_PLAN_S, "a week", s)
}

/// `v` (read from `text`) if it is at most `limit` seconds, named `what` in the refusal.
fn at_most(v: f64, limit: f64, what: &str, text: &str) -> std::result::Result<f64, String> {
    if v > limit {
        return Err(format!("at most {limit} s ({what}), not {text}"));
    }
    Ok(v)
}

fn main() -> ExitCode {
    cli::run("gyro-sim", || match cli::parse::<Cli>()?.mode {
        Mode::Serve(args) => serve::serve(args),
        Mode::Record {
            config,
            plan,
            out,
            idle_s,
        } => record(&config, &plan, &out, idle_s),
        Mode::Handheld {
            config,
            out,
            turns,
            first_rest_s,
            rest_s,
            turn_s,
            seed,
        } => {
            let session = gyrocal_sim::handheld::Session {
                first_rest_s,
                rest_s,
                turn_s,
                turns: turns as usize,
                seed,
                ..Default::default()
            };
            handheld(&config, &out, &session)
        }
        Mode::Static {
            config,
            duration,
            output,
            seed,
            ulog,
        } => static_recording(&config, duration, output, seed, ulog.as_deref()),
    })
}

/// `record`: the plan run on the simulated table, into OUT's raw.csv, truth.csv and
/// events.ndjson.
fn record(config: &Path, plan: &Path, out: &Path, idle_s: f64) -> Result<()> {
    let cfg = SimConfig::load(config)?;
    let plan = cli::files::plan(plan)?;
    std::fs::create_dir_all(out)
        .map_err(|e| Error::io(out.display().to_string(), e).into_usage())?;
    let mut raw = RecordWriter::new(Format::Csv, &RAW, create(out.join("raw.csv"))?, false)?;
    let mut truth = RecordWriter::new(Format::Csv, &TRUTH, create(out.join("truth.csv"))?, false)?;
    let mut log = create(out.join("events.ndjson"))?;
    let mut failure: Option<Error> = None;
    let mut keep = |r: Result<()>| {
        if let (Err(e), None) = (r, &failure) {
            failure = Some(e);
        }
    };
    let mut log_failure = None;
    let bar = cli::Progress::new(plan.plateaus().len() as u64, "plateaus");
    let mut dwelt = 0;
    let run = rig::run_plan(
        &cfg,
        &plan,
        idle_s,
        &mut |s| {
            keep(raw.write(&raw_cells(s)));
            let q = s.attitude.quaternion();
            let (p, r, h) = gyrocal::attitude::euler_deg(*q);
            keep(truth.write(&[
                Cell::Num(s.t),
                Cell::Num(s.rate_dps.x),
                Cell::Num(s.rate_dps.y),
                Cell::Num(s.rate_dps.z),
                Cell::Num(q.w),
                Cell::Num(q.i),
                Cell::Num(q.j),
                Cell::Num(q.k),
                Cell::Num(p),
                Cell::Num(r),
                Cell::Num(h),
            ]));
        },
        &mut |e| {
            if let Err(err) = writeln!(log, "{}", e.to_line()) {
                log_failure.get_or_insert(err);
            }
            if e.event == gyrocal::events::Kind::DwellEnd
                && let Some(bar) = &bar
            {
                dwelt += 1;
                bar.set(dwelt);
            }
        },
    );
    drop(bar);
    raw.flush()?;
    truth.flush()?;
    log.flush().map_err(|e| Error::io("events.ndjson", e))?;
    if let Some(e) = failure {
        return Err(e);
    }
    if let Some(e) = log_failure {
        return Err(Error::io("events.ndjson", e));
    }
    run
}

/// `handheld`: a session of rests and turns by hand, into OUT's raw.csv and truth.json.
fn handheld(config: &Path, out: &Path, session: &gyrocal_sim::handheld::Session) -> Result<()> {
    let cfg = SimConfig::load(config)?;
    std::fs::create_dir_all(out)
        .map_err(|e| Error::io(out.display().to_string(), e).into_usage())?;
    let mut raw = RecordWriter::new(Format::Csv, &RAW[..7], create(out.join("raw.csv"))?, false)?;
    let mut failure = None;
    let spans = gyrocal_sim::handheld::run(&cfg, session, &mut |s| {
        if failure.is_none()
            && let Err(e) = raw.write(&raw_cells(s)[..7])
        {
            failure = Some(e);
        }
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    raw.flush()?;
    let m = gyrocal_sim::Instrument::new(&cfg)?.matrix();
    let rows = |m: &[[f64; 3]; 3]| serde_json::json!(m);
    let truth = serde_json::json!({
        "gyro": {"matrix": gyrocal::cal::matrix_json(&m), "bias": cfg.gyro.bias_counts},
        "accel": {"matrix": rows(&cfg.accel.matrix), "bias": cfg.accel.bias_g},
        "rests": spans.iter().map(|r| [r.start_t, r.end_t]).collect::<Vec<_>>(),
    });
    let path = out.join("truth.json");
    std::fs::write(&path, format!("{truth:#}\n"))
        .map_err(|e| Error::io(path.display().to_string(), e))
}

/// `static`: the instrument at rest for DURATION seconds, on stdout.
fn static_recording(
    config: &Path,
    duration: f64,
    output: Format,
    seed: Option<u64>,
    ulog: Option<&Path>,
) -> Result<()> {
    let mut cfg = SimConfig::load(config)?;
    if let Some(s) = seed {
        cfg.seed = s;
    }
    let mut outs = cli::Outputs::new([Some(config)])?;
    if let Some(path) = ulog {
        outs.claim("--ulog", path)?;
    }
    let io_err = |e: std::io::Error| Error::io("--ulog", e);
    let mut log = ulog.map(|_| ulog::Log::new()).transpose().map_err(io_err)?;
    let mut w = RecordWriter::stdout(output, &RAW, false)?;
    let mut failure = None;
    let bar = cli::Progress::new(duration.ceil() as u64, "s");
    let mut start = None;
    rig::run_static(&cfg, duration, &mut |s| {
        if let Some(bar) = &bar {
            let t0 = *start.get_or_insert(s.t);
            bar.set((s.t - t0) as u64);
        }
        if failure.is_none()
            && let Err(e) = w.write(&raw_cells(s))
        {
            failure = Some(e);
        }
        if failure.is_none()
            && let Some(l) = &mut log
            && let Err(e) = l.push(s)
        {
            failure = Some(io_err(e));
        }
    })?;
    drop(bar);
    if let Some(e) = failure {
        return Err(e);
    }
    w.flush()?;
    if let (Some(path), Some(l)) = (ulog, log) {
        outs.write(path, &l.finish().map_err(io_err)?)?;
    }
    outs.finish()
}
