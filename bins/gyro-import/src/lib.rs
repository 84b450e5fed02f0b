//! gyro-import (and gyro-bag, its old name): recordings of other systems as record streams
//! (contract sections 8.6 and 9.1). The kind is told from the content: a ROS recording, a PX4
//! ULog, an ArduPilot DataFlash log, a CSV file in a known layout or one that `--layout`
//! describes, an x-io export folder.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, ValueEnum};
use gyrocal_cli as cli;
use gyrocal_core::{Error, Result};
use gyrocal_flightlog::{dataflash, ulog};
use gyrocal_records::Format;

pub mod flight;
pub mod layouts;
mod ros;
pub mod series;

use series::Series;

/// Turn another system's recording into records: `t` in seconds of the recording's clock,
/// `gx gy gz` in deg/s, `ax ay az` in g, `mx my mz` in uT, `temp` in deg C, and with
/// `--attitude-topic` the recorder's own attitude as `ref_q0..ref_q3` (body to ENU).
///
/// PATH is told by its content:
///
/// - a ROS 1 bag, a ROS 2 bag folder (sqlite3 or MCAP), a `.db3` or an MCAP file: one
///   record per sensor_msgs/Imu message on --topic (needed);
///
/// - a PX4 ULog (`.ulg`): --topic sensor_combined by default, or sensor_gyro:N (with its
///   temperature), and --accel-topic sensor_accel:N, --mag-topic sensor_mag:N or
///   vehicle_magnetometer, --attitude-topic vehicle_attitude;
///
/// - an ArduPilot DataFlash log (`.bin`): --topic IMU (instance 0) by default, or IMU:N,
///   with its temperature T; --mag-topic MAG, --attitude-topic ATT;
///
/// - a CSV file of EuRoC / TUM-VI (imu0/data.csv), x-io (NGIMU, the Fusion example, x-IMU3's
///   Inertial.csv), imucal (with --sample-rate-hz) or pyulog's ulog2csv; an x-IMU3 export
///   folder (Inertial.csv joined with Magnetometer.csv and Temperature.csv); any CSV layout
///   that --layout FILE describes. For CSV files, --accel-topic, --mag-topic and --temp-topic
///   name further files.
///
/// Flight logs keep the vehicle's body axes as the firmware logs them: forward, right, down.
/// Joined sources give the latest value at or before each record's time; records before
/// every joined source has a value are left out and counted on stderr (--keep-partial keeps
/// them). Units: rad/s times 180/pi, m/s^2 divided by 9.80665, gauss times 100, milligauss
/// times 0.1, tesla times 1e6.
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    long_about,
    after_help = "Examples:\n  gyro-import flight.ulg --list\n  gyro-import flight.ulg --topic sensor_gyro:0 | gyro-fitk thermal --px4-params\n  gyro-import 00000042.BIN --topic IMU:1 --mag-topic MAG --attitude-topic ATT > flight.csv\n  gyro-import MH_01_easy/mav0/imu0/data.csv | gyro-allan --imu-yaml imu.yaml > adev.csv\n  gyro-import run.bag --topic /imu/data --mag-topic /mag > run.csv\n  gyro-import log.csv --layout my-logger.toml"
)]
pub struct Cli {
    /// The recording: a file or a folder.
    #[arg(value_name = "PATH")]
    pub path: PathBuf,

    /// The gyro's source: a ROS Imu topic, a ULog topic[:instance], a DataFlash message[:instance].
    #[arg(long, value_name = "TOPIC")]
    pub topic: Option<String>,

    /// The accelerometer's source, when not --topic's (`ax ay az`).
    #[arg(long, value_name = "TOPIC")]
    pub accel_topic: Option<String>,

    /// The magnetometer's source (`mx my mz`, uT).
    #[arg(long, value_name = "TOPIC")]
    pub mag_topic: Option<String>,

    /// A temperature source (`temp`, deg C), when --topic's has none.
    #[arg(long, value_name = "TOPIC")]
    pub temp_topic: Option<String>,

    /// The recorder's own attitude (`ref_q0..ref_q3`, body to ENU): ULog vehicle_attitude,
    /// DataFlash ATT, or a ROS Imu topic's orientation.
    #[arg(long, value_name = "TOPIC")]
    pub attitude_topic: Option<String>,

    /// ROS recordings: which time `t` is, the message's header stamp or the time the
    /// recorder logged it.
    #[arg(long, value_enum, default_value_t = TimeSource::Header)]
    pub time: TimeSource,

    /// Print what the recording holds as records: topic, type, messages, rate_hz, start_s,
    /// end_s, and for flight logs the calibration parameters stored in them (type
    /// `parameter`, with their value).
    #[arg(long)]
    pub list: bool,

    /// Keep the records that come before every joined source has a value, with those values
    /// empty; by default they are left out and counted on stderr.
    #[arg(long)]
    pub keep_partial: bool,

    /// Take a flight log that ends inside its last message (cut at power-off) as whole:
    /// exit 0 with a note instead of 1.
    #[arg(long)]
    pub accept_cut_end: bool,

    /// A TOML file that says which CSV column is which, its unit, and the time's column,
    /// unit and origin (docs/import.md).
    #[arg(long, value_name = "FILE")]
    pub layout: Option<PathBuf>,

    /// The sample rate of a CSV file without a time column (imucal's).
    #[arg(long, value_name = "HZ")]
    pub sample_rate_hz: Option<f64>,

    /// Output format.
    #[arg(long, value_name = "csv|ndjson", default_value = "csv", value_parser = cli::format_parser())]
    pub output: Format,
}

impl Cli {
    /// Whether ROS times are the recorder's.
    pub fn log_time(&self) -> bool {
        self.time == TimeSource::Log
    }
}

/// Which time a ROS record takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TimeSource {
    /// The message's header stamp.
    Header,
    /// The time the recorder logged the message.
    Log,
}

/// m/s^2 per g (contract section 8.6).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// What a source gives the records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The gyro (and, unless --accel-topic, the accelerometer of the same messages).
    Gyro,
    /// The accelerometer.
    Accel,
    /// The magnetometer.
    Mag,
    /// A temperature.
    Temp,
    /// The recorder's attitude.
    Attitude,
}

impl Role {
    /// The flag that names the role's source.
    pub fn flag(self) -> &'static str {
        match self {
            Role::Gyro => "--topic",
            Role::Accel => "--accel-topic",
            Role::Mag => "--mag-topic",
            Role::Temp => "--temp-topic",
            Role::Attitude => "--attitude-topic",
        }
    }

    /// The record columns the role gives at most.
    pub fn columns(self) -> &'static [&'static str] {
        match self {
            Role::Gyro => &["gx", "gy", "gz", "ax", "ay", "az"],
            Role::Accel => &["ax", "ay", "az"],
            Role::Mag => &["mx", "my", "mz"],
            Role::Temp => &["temp"],
            Role::Attitude => &["ref_q0", "ref_q1", "ref_q2", "ref_q3"],
        }
    }

    /// What the role's values are, for messages.
    pub fn what(self) -> &'static str {
        match self {
            Role::Gyro => "angular rates",
            Role::Accel => "accelerations",
            Role::Mag => "a magnetic field",
            Role::Temp => "a temperature",
            Role::Attitude => "an attitude",
        }
    }

    /// The PX4 topic of the role's sensor, for messages.
    pub fn topic_name(self) -> &'static str {
        match self {
            Role::Gyro => "sensor_gyro",
            Role::Accel => "sensor_accel",
            Role::Mag => "sensor_mag",
            Role::Temp => "temperature",
            Role::Attitude => "vehicle_attitude",
        }
    }
}

/// Runs the program under `name` (`gyro-import`, or `gyro-bag` as it was called before).
pub fn main(name: &'static str) -> ExitCode {
    cli::run(name, || {
        let args: Cli = cli::parse_named(name)?;
        run(&args, name)
    })
}

/// The kinds of recording, told from the content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Ros,
    ULog,
    DataFlash,
    XioFolder,
    Csv,
}

fn kind_of(path: &Path) -> Result<Kind> {
    use std::io::Read;
    let place = path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|e| Error::io(&place, e).into_usage())?;
    if meta.is_dir() {
        if path.join("metadata.yaml").is_file() {
            return Ok(Kind::Ros);
        }
        if layouts::xio_folder(path).is_some() {
            return Ok(Kind::XioFolder);
        }
        return Err(Error::usage(
            place,
            "a folder that is neither a ROS 2 bag (no metadata.yaml) nor an x-io export (no Inertial.csv or sensors.csv)",
        ));
    }
    if !meta.is_file() {
        return Err(Error::usage(
            place,
            "not a file or a folder (a pipe or a device?): a recording is read by seeking, so save it to a file first",
        ));
    }
    let mut head = Vec::with_capacity(16);
    std::fs::File::open(path)
        .and_then(|f| f.take(16).read_to_end(&mut head))
        .map_err(|e| Error::io(&place, e).into_usage())?;
    if ulog::is_ulog(&head) {
        return Ok(Kind::ULog);
    }
    if dataflash::is_dataflash(&head) {
        return Ok(Kind::DataFlash);
    }
    let ros = [
        gyrocal_bag::ros1::MAGIC,
        gyrocal_bag::mcapfile::MAGIC,
        gyrocal_bag::ros2::SQLITE_MAGIC,
    ];
    if ros.iter().any(|m| head.starts_with(m))
        || head.starts_with(b"#ROSBAG V")
        || path.file_name().is_some_and(|n| n == "metadata.yaml")
    {
        return Ok(Kind::Ros);
    }
    let text = head
        .iter()
        .all(|&b| b == b'\t' || b == b'\r' || b == b'\n' || (0x20..0x7f).contains(&b) || b >= 0x80);
    if text && !head.is_empty() {
        return Ok(Kind::Csv);
    }
    Err(Error::usage(
        place,
        format!(
            "not a recording gyro-import knows: not a ULog, a DataFlash log, a ROS recording or a CSV file (it starts with {})",
            gyrocal_core::shown_bytes(&head[..head.len().min(12)])
        ),
    ))
}

fn run(args: &Cli, program: &str) -> Result<()> {
    let kind = kind_of(&args.path)?;
    if kind != Kind::Ros && args.time != TimeSource::Header {
        return Err(Error::usage(
            "--time",
            "applies to ROS recordings only; other logs have one clock",
        ));
    }
    let (series, failure) = match kind {
        Kind::Ros => {
            let mut rec = gyrocal_bag::open(&args.path)?;
            let bar = Bar::new(program, rec.size());
            feedback(rec.as_mut(), &bar);
            if args.list {
                return ros::list(rec.as_mut(), args.output);
            }
            ros::read(rec.as_mut(), args, &ros_wanted(args)?)?
        }
        Kind::ULog => {
            let mut log = ulog::ULog::open(&args.path)?;
            let place = args.path.display().to_string();
            let bar = Bar::new(program, log.size());
            if let Some(b) = bar.0.clone() {
                log.set_progress(Box::new(move |n| b.inc(n)));
            }
            if args.list {
                return flight::list_ulog(&mut log, &place, args.output, args.accept_cut_end);
            }
            {
                let wanted = flight_wanted(args, "sensor_combined")?;
                let stream = (wanted.len() == 1).then_some(args.output);
                flight::read_ulog(&mut log, &place, &wanted, args.accept_cut_end, stream)?
            }
        }
        Kind::DataFlash => {
            let mut log = dataflash::DataFlash::open(&args.path)?;
            let place = args.path.display().to_string();
            let bar = Bar::new(program, log.size());
            if let Some(b) = bar.0.clone() {
                log.set_progress(Box::new(move |n| b.inc(n)));
            }
            if args.list {
                return flight::list_dataflash(&mut log, &place, args.output, args.accept_cut_end);
            }
            {
                let wanted = flight_wanted(args, "IMU")?;
                let stream = (wanted.len() == 1).then_some(args.output);
                flight::read_dataflash(&mut log, &place, &wanted, args.accept_cut_end, stream)?
            }
        }
        Kind::XioFolder | Kind::Csv => read_csv_kinds(args, kind)?,
    };
    write(args, series, failure)
}

/// Sorts the series, writes the records, and reports what was left out and why the read
/// stopped, if it did.
fn write(args: &Cli, mut series: Vec<Series>, failure: Option<Error>) -> Result<()> {
    if series[0].is_streaming() {
        let backwards = series[0].finish()?;
        if backwards > 0 {
            cli::note(format!(
                "{backwards} record(s) are earlier than the record before them; they are written in the order the log has them"
            ));
        }
        if failure.is_none() && series[0].is_empty() {
            return Err(Error::data(
                series[0].source.clone(),
                format!(
                    "no message in {}, so there is no record to write",
                    args.path.display()
                ),
            ));
        }
        return failure.map_or(Ok(()), Err);
    }
    for s in &mut series {
        s.sort();
    }
    let (primary, joins) = series
        .split_first()
        .expect("the gyro's series is always there");
    if failure.is_none() && primary.is_empty() {
        return Err(Error::data(
            primary.source.clone(),
            format!(
                "no message in {}, so there is no record to write",
                args.path.display()
            ),
        ));
    }
    let left_out = series::write(primary, joins, args.output, args.keep_partial)?;
    if left_out > 0 {
        cli::note(format!(
            "left out the first {left_out} record(s), before every joined source had a value (--keep-partial keeps them, with those fields empty)"
        ));
    }
    failure.map_or(Ok(()), Err)
}

/// A bar by bytes read, for a recording of [`cli::PROGRESS_MIN_BYTES`] or more, on stderr when
/// it is a terminal and stdout is not (the records would be drawn over); cleared when dropped.
struct Bar(Option<indicatif::ProgressBar>);

impl Bar {
    fn new(program: &str, size: u64) -> Bar {
        use std::io::IsTerminal;
        if size < cli::PROGRESS_MIN_BYTES || std::io::stdout().is_terminal() {
            return Bar(None);
        }
        let bar = cli::progress_bar(
            size,
            &format!(
                "{program} {{bar:40}} {{bytes}}/{{total_bytes}} {{bytes_per_sec}}, {{eta}} left"
            ),
        );
        if let Some(b) = &bar {
            b.tick();
        }
        Bar(bar)
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        if let Some(b) = &self.0 {
            b.finish_and_clear();
        }
    }
}

fn feedback(rec: &mut dyn gyrocal_bag::Recording, bar: &Bar) {
    let bar = bar.0.clone();
    let notes_bar = bar.clone();
    rec.set_feedback(gyrocal_bag::Feedback::new(
        move |n| {
            if let Some(b) = &bar {
                b.inc(n);
            }
        },
        move |msg| match &notes_bar {
            Some(b) => b.suspend(|| cli::note(msg)),
            None => cli::note(msg),
        },
    ));
}

/// The flags that name sources, with their roles, the gyro's first.
fn named(args: &Cli) -> [(Role, &Option<String>); 5] {
    [
        (Role::Gyro, &args.topic),
        (Role::Accel, &args.accel_topic),
        (Role::Mag, &args.mag_topic),
        (Role::Temp, &args.temp_topic),
        (Role::Attitude, &args.attitude_topic),
    ]
}

/// The ROS topics asked for: --topic is needed, and one topic serves one role (but the
/// gyro's Imu topic may give its own orientation).
fn ros_wanted(args: &Cli) -> Result<Vec<(Role, String)>> {
    if args.topic.is_none() {
        return Err(Error::usage(
            "--topic",
            "a ROS recording needs --topic (its Imu topic); --list shows the topics",
        ));
    }
    let mut wanted: Vec<(Role, String)> = Vec::new();
    for (role, topic) in named(args) {
        let Some(topic) = topic else { continue };
        if let Some((other, _)) = wanted
            .iter()
            .find(|(r, t)| t == topic && !(role == Role::Attitude && *r == Role::Gyro))
        {
            return Err(Error::usage_msg(format!(
                "{} and {} name the same topic {topic}",
                other.flag(),
                role.flag()
            )));
        }
        wanted.push((role, topic.clone()));
    }
    Ok(wanted)
}

/// The flight-log sources asked for, the gyro's `default` when --topic is not given.
fn flight_wanted(args: &Cli, default: &str) -> Result<Vec<flight::Wanted>> {
    let mut wanted = Vec::new();
    for (role, topic) in named(args) {
        let text = match (role, topic) {
            (_, Some(t)) => t.as_str(),
            (Role::Gyro, None) => default,
            _ => continue,
        };
        let source = flight::Source::parse(role.flag(), text)?;
        wanted.push(flight::Wanted { role, source });
    }
    Ok(wanted)
}

/// CSV files and x-io folders: PATH's file (or the folder's) first, then the files that
/// --accel-topic, --mag-topic and --temp-topic name, each in its own layout.
fn read_csv_kinds(args: &Cli, kind: Kind) -> Result<(Vec<Series>, Option<Error>)> {
    if args.attitude_topic.is_some() {
        return Err(Error::usage(
            "--attitude-topic",
            "CSV layouts carry no attitude that gyro-import reads",
        ));
    }
    if args.topic.is_some() {
        return Err(Error::usage(
            "--topic",
            "a CSV file is one source; PATH names it",
        ));
    }
    let layout = args
        .layout
        .as_deref()
        .map(layouts::Layout::from_file)
        .transpose()?;
    let mut files: Vec<(Role, PathBuf)> = match kind {
        Kind::XioFolder => layouts::xio_folder(&args.path)
            .unwrap_or_default()
            .into_iter()
            .enumerate()
            .map(|(i, p)| (if i == 0 { Role::Gyro } else { Role::Temp }, p))
            .collect(),
        _ => vec![(Role::Gyro, args.path.clone())],
    };
    for (role, topic) in named(args).into_iter().skip(1) {
        if let Some(t) = topic {
            files.push((role, PathBuf::from(t)));
        }
    }
    let mut series = Vec::new();
    for (i, (flag_role, path)) in files.iter().enumerate() {
        let given = if i == 0 { layout.as_ref() } else { None };
        // An export folder's files are PATH's; only a flag's file is named by its flag.
        let flag = if i == 0 || kind == Kind::XioFolder {
            "PATH"
        } else {
            flag_role.flag()
        };
        let stream = (files.len() == 1).then_some(args.output);
        let (s, role, failure) = layouts::read_csv(path, flag, given, args.sample_rate_hz, stream)?;
        if i == 0 && role != Role::Gyro {
            return Err(Error::usage(
                path.display().to_string(),
                format!(
                    "holds {}, not the gyro's rates: give the gyro's file as PATH and this one with {}",
                    role.what(),
                    role.flag()
                ),
            ));
        }
        if i > 0 && kind == Kind::Csv && role != *flag_role && role != Role::Gyro {
            return Err(Error::usage(
                flag_role.flag(),
                format!(
                    "{} holds {}, not {}",
                    path.display(),
                    role.what(),
                    flag_role.what()
                ),
            ));
        }
        series.push(s);
        if let Some(e) = failure {
            return Ok((series, Some(e)));
        }
    }
    Ok((series, None))
}
