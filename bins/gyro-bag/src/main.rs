//! gyro-bag: ROS 1 bags, ROS 2 bags and MCAP files as record streams (contract section 8.6).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, ValueEnum};
use gyrocal_bag::{Feedback, MsgType, Recording, Topic, msg};
use gyrocal_cli as cli;
use gyrocal_core::{Error, Result};
use gyrocal_records::{Cell, Format, RecordWriter};

/// Turn the IMU messages of a ROS recording into records: one per `sensor_msgs/Imu` message
/// on `--topic`, with `t` in seconds, `gx gy gz` in deg/s and `ax ay az` in g.
///
/// PATH is a ROS 1 bag (format 2.0, chunks uncompressed, bz2 or lz4), a ROS 2 bag folder
/// (sqlite3 or MCAP storage, several files in the order of metadata.yaml), a single ROS 2
/// `.db3` file or a single MCAP file (chunks uncompressed, zstd or lz4; CDR or ROS 1
/// messages). Nothing else needs to be installed: no ROS, no Python.
///
/// `--mag-topic` (sensor_msgs/MagneticField) adds `mx my mz` in microtesla, `--temp-topic`
/// (sensor_msgs/Temperature) adds `temp` in deg C, and `--accel-topic` takes `ax ay az` from
/// another Imu topic (a RealSense publishes its accelerometer and its gyro apart): each is the
/// latest value at or before the record's time; records before every joined topic has a value
/// are left out and counted on stderr (--keep-partial keeps them). Records come out in
/// time order even when the recording's are not (several publishers, network delays).
///
/// Units: rad/s times 180/pi, m/s^2 divided by 9.80665, tesla times 1e6.
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    long_about,
    after_help = "Examples:\n  gyro-bag run.bag --list\n  gyro-bag run.bag --topic /imu/data | gyro-allan --imu-yaml imu.yaml > adev.csv\n  gyro-bag rosbag2_2024_05_01/ --topic /imu --mag-topic /mag --temp-topic /imu/temp > run.csv\n  gyro-bag realsense.mcap --topic /camera/gyro/sample --accel-topic /camera/accel/sample"
)]
struct Cli {
    /// The recording: a .bag file, a ROS 2 bag folder, a .db3 file or an .mcap file.
    #[arg(value_name = "PATH")]
    path: PathBuf,

    /// The sensor_msgs/Imu topic: one record per message.
    #[arg(long, value_name = "TOPIC", required_unless_present = "list")]
    topic: Option<String>,

    /// A sensor_msgs/Imu topic whose linear acceleration gives `ax ay az` (instead of --topic's).
    #[arg(long, value_name = "TOPIC")]
    accel_topic: Option<String>,

    /// A sensor_msgs/MagneticField topic: adds `mx my mz` (uT).
    #[arg(long, value_name = "TOPIC")]
    mag_topic: Option<String>,

    /// A sensor_msgs/Temperature topic: adds `temp` (deg C).
    #[arg(long, value_name = "TOPIC")]
    temp_topic: Option<String>,

    /// Which time `t` is: the message's header stamp, or the time the recorder logged it.
    #[arg(long, value_enum, default_value_t = TimeSource::Header)]
    time: TimeSource,

    /// Print the recording's topics as records: topic, type, messages, rate_hz, start_s,
    /// end_s (log times). From the index, summary or tables when there is one, reading no
    /// message; else by reading the recording through.
    #[arg(long)]
    list: bool,

    /// Keep the records that come before every joined topic (--accel-topic, --mag-topic,
    /// --temp-topic) has a value, with those values empty; by default they are left out and
    /// counted on stderr, so that the stream feeds every program as it is.
    #[arg(long)]
    keep_partial: bool,

    /// Output format.
    #[arg(long, value_name = "csv|ndjson", default_value = "csv", value_parser = cli::format_parser())]
    output: Format,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum TimeSource {
    Header,
    Log,
}

/// m/s^2 per g (contract section 8.6).
const STANDARD_GRAVITY: f64 = 9.80665;

fn main() -> ExitCode {
    cli::run("gyro-bag", || {
        let args: Cli = cli::parse()?;
        let mut rec = gyrocal_bag::open(&args.path)?;
        let bar = cli::progress_bar(
            rec.size(),
            "{bytes}/{total_bytes} {wide_bar} {bytes_per_sec} eta {eta}",
        );
        let notes_bar = bar.clone();
        rec.set_feedback(Feedback::new(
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
        if args.list {
            return list(rec.as_mut(), args.output);
        }
        extract(rec.as_mut(), &args)
    })
}

fn list(rec: &mut dyn Recording, format: Format) -> Result<()> {
    let topics = rec.list()?;
    let mut out = RecordWriter::stdout(
        format,
        &["topic", "type", "messages", "rate_hz", "start_s", "end_s"],
        false,
    )?;
    for t in &topics {
        let span = match (t.first_ns, t.last_ns) {
            (Some(a), Some(b)) => Some((a, b)),
            _ => None,
        };
        let rate = span
            .filter(|&(a, b)| b > a && t.count >= 2)
            .map(|(a, b)| (t.count - 1) as f64 / ((b - a) as f64 * 1e-9));
        let cell = |v: Option<f64>| v.map_or(Cell::Missing, Cell::Num);
        out.write(&[
            Cell::Text(&t.name),
            Cell::Text(&t.type_name),
            Cell::Int(i64::try_from(t.count).unwrap_or(i64::MAX)),
            cell(rate),
            cell(span.map(|s| seconds(s.0))),
            cell(span.map(|s| seconds(s.1))),
        ])?;
    }
    out.flush()
}

/// Nanoseconds as seconds: the whole seconds exactly, then the fraction, one rounding each.
fn seconds(ns: i64) -> f64 {
    let s = ns.div_euclid(1_000_000_000);
    let n = ns.rem_euclid(1_000_000_000);
    s as f64 + n as f64 / 1e9
}

/// The roles of the topics asked for, in the order of the `wanted` list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Imu,
    Accel,
    Mag,
    Temp,
}

impl Role {
    /// A message's values in the records' units (contract 8.6): rates rad/s to deg/s,
    /// acceleration m/s^2 to g, field tesla to uT. A NaN or infinite value, or a finite one
    /// that the conversion takes beyond f64, is an error at its message: written as an empty
    /// field it would only fail downstream, far from its cause.
    fn to_record_units(self, v: [f64; 6]) -> std::result::Result<[f64; 6], String> {
        let mut out = v;
        for (i, (o, &x)) in out.iter_mut().zip(&v).enumerate() {
            *o = match self {
                Role::Imu | Role::Accel if i < 3 => x.to_degrees(),
                Role::Imu | Role::Accel => x / STANDARD_GRAVITY,
                Role::Mag => x * 1e6,
                Role::Temp => x,
            };
            if !x.is_finite() {
                return Err(format!("{} is {x}", self.field(i)));
            }
            if !o.is_finite() {
                return Err(format!(
                    "{} {x:e} is beyond the range of the records' unit",
                    self.field(i)
                ));
            }
        }
        Ok(out)
    }

    /// The message field that value `i` of [`msg::decode`] comes from.
    fn field(self, i: usize) -> &'static str {
        const IMU: [&str; 6] = [
            "angular_velocity.x",
            "angular_velocity.y",
            "angular_velocity.z",
            "linear_acceleration.x",
            "linear_acceleration.y",
            "linear_acceleration.z",
        ];
        match self {
            Role::Imu | Role::Accel => IMU[i],
            Role::Mag => [
                "magnetic_field.x",
                "magnetic_field.y",
                "magnetic_field.z",
                "",
                "",
                "",
            ][i],
            Role::Temp => "temperature",
        }
    }

    fn flag(self) -> &'static str {
        match self {
            Role::Imu => "--topic",
            Role::Accel => "--accel-topic",
            Role::Mag => "--mag-topic",
            Role::Temp => "--temp-topic",
        }
    }

    fn msg_type(self) -> MsgType {
        match self {
            Role::Imu | Role::Accel => MsgType::Imu,
            Role::Mag => MsgType::MagneticField,
            Role::Temp => MsgType::Temperature,
        }
    }
}

/// Every wanted topic is there, of the right type and in an encoding that is decoded.
fn check_topics(path: &Path, topics: &[Topic], wanted: &[(Role, String)]) -> Result<()> {
    for (role, name) in wanted {
        let place = format!("{} {name}", role.flag());
        let Some(t) = topics.iter().find(|t| t.name == *name) else {
            let mut there: Vec<String> = topics
                .iter()
                .map(|t| format!("{} ({})", t.name, t.type_name))
                .collect();
            if there.is_empty() {
                there.push("none".into());
            }
            return Err(Error::usage(
                place,
                format!(
                    "no such topic in {}; its topics: {}",
                    path.display(),
                    there.join(", ")
                ),
            ));
        };
        if MsgType::of(&t.type_name) != Some(role.msg_type()) {
            return Err(Error::usage(
                place,
                format!("is {}, not {}", t.type_name, role.msg_type().name()),
            ));
        }
        if t.encoding.is_none() {
            return Err(Error::usage(
                place,
                "its messages are in an encoding other than cdr or ros1",
            ));
        }
    }
    Ok(())
}

/// One decoded message: its time (header or log, as asked) and values in the records' units.
#[derive(Debug, Clone, Copy)]
struct Sample {
    t_ns: i64,
    values: [f64; 6],
}

fn extract(rec: &mut dyn Recording, args: &Cli) -> Result<()> {
    let mut wanted: Vec<(Role, String)> = Vec::new();
    for (role, topic) in [
        (Role::Imu, &args.topic),
        (Role::Accel, &args.accel_topic),
        (Role::Mag, &args.mag_topic),
        (Role::Temp, &args.temp_topic),
    ] {
        if let Some(topic) = topic {
            if let Some((other, _)) = wanted.iter().find(|(_, t)| t == topic) {
                return Err(Error::usage_msg(format!(
                    "{} and {} name the same topic {topic}",
                    other.flag(),
                    role.flag()
                )));
            }
            wanted.push((role, topic.clone()));
        }
    }
    if let Some(topics) = rec.indexed_topics()? {
        check_topics(&args.path, &topics, &wanted)?;
    }
    let names: Vec<String> = wanted.iter().map(|(_, t)| t.clone()).collect();
    let mut samples: Vec<Vec<Sample>> = vec![Vec::new(); wanted.len()];
    let mut counts = vec![0u64; wanted.len()];
    let path = args.path.display().to_string();
    let header_time = args.time == TimeSource::Header;
    let read = rec.read(&names, &mut |w, type_name, log_ns, enc, data| {
        let (role, topic) = &wanted[w];
        counts[w] += 1;
        // A recording without an index names a topic's type only when its messages come.
        if counts[w] == 1 && MsgType::of(type_name) != Some(role.msg_type()) {
            return Err(Error::usage(
                format!("{} {topic}", role.flag()),
                format!("is {type_name}, not {}", role.msg_type().name()),
            ));
        }
        let bad = |what: String| {
            Error::data(
                format!("{path}: {topic} message {}", counts[w]),
                format!(
                    "{what} (a {} logged at {} s); every record before it was written",
                    role.msg_type().name(),
                    seconds(log_ns)
                ),
            )
        };
        let d = msg::decode(role.msg_type(), enc, data).map_err(|e| bad(e.to_string()))?;
        samples[w].push(Sample {
            t_ns: if header_time { d.stamp_ns } else { log_ns },
            values: role.to_record_units(d.values).map_err(bad)?,
        });
        Ok(())
    });
    let failure = match read {
        Ok(topics) => {
            check_topics(&args.path, &topics, &wanted)?;
            None
        }
        // A usage error (a topic of another type) is found before any record is kept.
        Err(e) if e.kind() == gyrocal_core::error::Kind::Usage => return Err(e),
        Err(e) => Some(e),
    };
    if header_time {
        // Drivers that leave the stamp unset give every message t = 0.
        let unset: usize = samples.iter().flatten().filter(|s| s.t_ns == 0).count();
        if unset > 0 {
            cli::note(format!(
                "{unset} messages have no header stamp (0); --time log takes the recorder's time instead"
            ));
        }
    }
    for s in &mut samples {
        // Stable: messages with one time keep their order in the file.
        s.sort_by_key(|s| s.t_ns);
    }
    if failure.is_none()
        && let Some(w) = counts.iter().position(|&n| n == 0)
    {
        let (role, topic) = &wanted[w];
        return Err(Error::data(
            format!("{} {topic}", role.flag()),
            format!(
                "the topic has 0 messages in {}, so there is no record to write",
                args.path.display()
            ),
        ));
    }
    let left_out = write(&wanted, &samples, args.output, args.keep_partial)?;
    if left_out > 0 {
        cli::note(format!(
            "left out the first {left_out} record(s), before every joined topic had a value (--keep-partial keeps them, with those fields empty)"
        ));
    }
    match failure {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Writes one record per sample of the Imu topic, each joined with the latest accelerometer,
/// magnetometer and temperature sample at or before its time. A record for which a joined
/// topic has no value yet is left out unless `keep_partial`; returns how many were.
fn write(
    wanted: &[(Role, String)],
    samples: &[Vec<Sample>],
    format: Format,
    keep_partial: bool,
) -> Result<u64> {
    let slot = |role| wanted.iter().position(|(r, _)| *r == role);
    let (imu, accel, mag, temp) = (
        slot(Role::Imu),
        slot(Role::Accel),
        slot(Role::Mag),
        slot(Role::Temp),
    );
    let mut columns = vec!["t", "gx", "gy", "gz", "ax", "ay", "az"];
    if mag.is_some() {
        columns.extend(["mx", "my", "mz"]);
    }
    if temp.is_some() {
        columns.push("temp");
    }
    let mut out = RecordWriter::stdout(format, &columns, false)?;
    let Some(imu) = imu else {
        return out.flush().map(|()| 0);
    };
    let mut left_out = 0u64;
    // For each joined topic: its samples and the index of the next one not yet taken.
    let mut joins: Vec<(&[Sample], usize)> = [accel, mag, temp]
        .iter()
        .map(|s| (s.map_or(&[][..], |i| samples[i].as_slice()), 0))
        .collect();
    let mut cells = Vec::with_capacity(columns.len());
    for s in &samples[imu] {
        let mut latest = [None; 3];
        for (j, (list, next)) in joins.iter_mut().enumerate() {
            while *next < list.len() && list[*next].t_ns <= s.t_ns {
                *next += 1;
            }
            latest[j] = next.checked_sub(1).map(|k| list[k].values);
        }
        let joined = [accel, mag, temp];
        if !keep_partial && (0..3).any(|j| joined[j].is_some() && latest[j].is_none()) {
            left_out += 1;
            continue;
        }
        cells.clear();
        cells.push(Cell::Num(seconds(s.t_ns)));
        cells.extend(s.values[..3].iter().map(|&w| Cell::Num(w)));
        let a = match accel {
            Some(_) => latest[0].map(|v| [v[3], v[4], v[5]]),
            None => Some([s.values[3], s.values[4], s.values[5]]),
        };
        match a {
            Some(a) => cells.extend(a.iter().map(|&v| Cell::Num(v))),
            None => cells.extend([Cell::Missing; 3]),
        }
        if mag.is_some() {
            match latest[1] {
                Some(m) => cells.extend(m[..3].iter().map(|&v| Cell::Num(v))),
                None => cells.extend([Cell::Missing; 3]),
            }
        }
        if temp.is_some() {
            cells.push(latest[2].map_or(Cell::Missing, |v| Cell::Num(v[0])));
        }
        out.write(&cells)?;
    }
    out.flush().map(|()| left_out)
}

#[cfg(test)]
mod tests {
    use super::Role;

    /// The contract's factors; NaN, infinity and an overflow refused, naming the field.
    #[test]
    fn record_units_and_their_range() {
        let v = Role::Imu
            .to_record_units([std::f64::consts::PI, 0.0, 0.0, 9.80665, 0.0, 0.0])
            .unwrap();
        assert_eq!(v[0], 180.0);
        assert_eq!(v[3], 1.0);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let e = Role::Imu
                .to_record_units([0.0, 0.0, bad, 0.0, 0.0, 0.0])
                .unwrap_err();
            assert!(e.contains("angular_velocity.z"), "{e}");
        }
        assert!(
            Role::Imu
                .to_record_units([1e308, 0.0, 0.0, 0.0, 0.0, 0.0])
                .is_err()
        );
        assert!(
            Role::Mag
                .to_record_units([1e303, 0.0, 0.0, 0.0, 0.0, 0.0])
                .is_err()
        );
        assert_eq!(
            Role::Mag
                .to_record_units([2e-5, 0.0, 0.0, 0.0, 0.0, 0.0])
                .unwrap()[0],
            20.0
        );
    }
}
