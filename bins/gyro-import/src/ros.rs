//! The ROS kinds (contract section 8.6): a ROS 1 bag, a ROS 2 bag folder, a `.db3` or an
//! MCAP file, their IMU messages turned into series.

use std::path::Path;

use gyrocal_bag::{MsgType, Recording, Topic, msg};
use gyrocal_core::{Error, Kind, Result};
use gyrocal_records::{Cell, Format, RecordWriter};

use crate::series::{Series, seconds};
use crate::{Cli, Role, STANDARD_GRAVITY};

/// `--list`: every topic with its type, count, rate and span.
pub fn list(rec: &mut dyn Recording, format: Format) -> Result<()> {
    let topics = rec.list()?;
    let mut out = RecordWriter::stdout(
        format,
        &["topic", "type", "messages", "rate_hz", "start_s", "end_s"],
        false,
    )?;
    for t in &topics {
        let span = t.first_ns.zip(t.last_ns);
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

fn msg_type(role: Role) -> MsgType {
    match role {
        Role::Gyro | Role::Accel | Role::Attitude => MsgType::Imu,
        Role::Mag => MsgType::MagneticField,
        Role::Temp => MsgType::Temperature,
    }
}

/// The message field that value `i` of a role's sample comes from.
fn field(role: Role, i: usize) -> &'static str {
    const IMU: [&str; 6] = [
        "angular_velocity.x",
        "angular_velocity.y",
        "angular_velocity.z",
        "linear_acceleration.x",
        "linear_acceleration.y",
        "linear_acceleration.z",
    ];
    match role {
        Role::Gyro | Role::Accel => IMU[i],
        Role::Mag => ["magnetic_field.x", "magnetic_field.y", "magnetic_field.z"][i.min(2)],
        Role::Temp => "temperature",
        Role::Attitude => [
            "orientation.w",
            "orientation.x",
            "orientation.y",
            "orientation.z",
        ][i.min(3)],
    }
}

/// A message's values in the records' units (contract 8.6): rates rad/s to deg/s,
/// acceleration m/s^2 to g, field tesla to uT; an orientation as scalar first. A NaN or
/// infinite value, or one that the conversion takes beyond f64, is an error at its message:
/// written as an empty field it would only fail downstream, far from its cause.
pub fn to_record_units(role: Role, d: &msg::Decoded) -> std::result::Result<Vec<f64>, String> {
    let v = d.values;
    let raw: Vec<f64> = match role {
        Role::Gyro => v.to_vec(),
        Role::Accel => v[3..].to_vec(),
        Role::Mag => v[..3].to_vec(),
        Role::Temp => v[..1].to_vec(),
        Role::Attitude => {
            let [x, y, z, w] = d.orientation;
            vec![w, x, y, z]
        }
    };
    let mut out = Vec::with_capacity(raw.len());
    for (i, &x) in raw.iter().enumerate() {
        let k = if role == Role::Accel { i + 3 } else { i };
        let o = match role {
            Role::Gyro | Role::Accel if k < 3 => x.to_degrees(),
            Role::Gyro | Role::Accel => x / STANDARD_GRAVITY,
            Role::Mag => x * 1e6,
            Role::Temp | Role::Attitude => x,
        };
        if !x.is_finite() {
            return Err(format!("{} is {x}", field(role, k)));
        }
        if !o.is_finite() {
            return Err(format!(
                "{} {x:e} is beyond the range of the records' unit",
                field(role, k)
            ));
        }
        out.push(o);
    }
    if role == Role::Attitude && out.iter().all(|&q| q == 0.0) {
        // A driver that estimates no orientation leaves it zero (REP 145): no value.
        out.iter_mut().for_each(|q| *q = f64::NAN);
    }
    Ok(out)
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
        if MsgType::of(&t.type_name) != Some(msg_type(*role)) {
            return Err(Error::usage(
                place,
                format!("is {}, not {}", t.type_name, msg_type(*role).name()),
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

/// Reads the wanted topics into series: the gyro's first. Returns them with the error that
/// stopped the read, if one did after some messages.
pub fn read(
    rec: &mut dyn Recording,
    args: &Cli,
    wanted: &[(Role, String)],
) -> Result<(Vec<Series>, Option<Error>)> {
    if let Some(topics) = rec.indexed_topics()? {
        check_topics(&args.path, &topics, wanted)?;
    }
    // One read serves every role; a topic may serve two (the gyro's Imu and its orientation).
    let mut names: Vec<String> = Vec::new();
    for (_, t) in wanted {
        if !names.contains(t) {
            names.push(t.clone());
        }
    }
    let accel_apart = wanted.iter().any(|(r, _)| *r == Role::Accel);
    let mut series: Vec<Series> = wanted
        .iter()
        .map(|(role, topic)| {
            let columns = match role {
                Role::Gyro if accel_apart => &["gx", "gy", "gz"][..],
                other => other.columns(),
            };
            Series::new(format!("{} {topic}", role.flag()), columns)
        })
        .collect();
    let mut counts = vec![0u64; names.len()];
    let path = args.path.display().to_string();
    let header_time = !args.log_time();
    let result = rec.read(&names, &mut |w, type_name, log_ns, enc, data| {
        let topic = &names[w];
        counts[w] += 1;
        for (s, (role, t)) in wanted.iter().enumerate() {
            if t != topic {
                continue;
            }
            let ty = msg_type(*role);
            // A recording without an index names a topic's type only when its messages come.
            if counts[w] == 1 && MsgType::of(type_name) != Some(ty) {
                return Err(Error::usage(
                    format!("{} {topic}", role.flag()),
                    format!("is {type_name}, not {}", ty.name()),
                ));
            }
            let bad = |what: String| {
                Error::data(
                    format!("{path}: {topic} message {}", counts[w]),
                    format!(
                        "{what} (a {} logged at {} s); every record before it was written",
                        ty.name(),
                        seconds(log_ns)
                    ),
                )
            };
            let d = msg::decode(ty, enc, data).map_err(|e| bad(e.to_string()))?;
            let v = to_record_units(*role, &d).map_err(bad)?;
            let t_ns = if header_time { d.stamp_ns } else { log_ns };
            let cut = if *role == Role::Gyro && accel_apart {
                3
            } else {
                v.len()
            };
            series[s].push(t_ns, &v[..cut])?;
        }
        Ok(())
    });
    let failure = match result {
        Ok(topics) => {
            check_topics(&args.path, &topics, wanted)?;
            None
        }
        // A usage error (a topic of another type) is found before any record is kept.
        Err(e) if e.kind() == Kind::Usage => return Err(e),
        Err(e) => Some(e),
    };
    if header_time {
        // Drivers that leave the stamp unset give every message t = 0.
        let unset: usize = series
            .iter()
            .map(|s| s.t_ns.iter().filter(|&&t| t == 0).count())
            .sum();
        if unset > 0 {
            gyrocal_cli::note(format!(
                "{unset} messages have no header stamp (0); --time log takes the recorder's time instead"
            ));
        }
    }
    if failure.is_none()
        && let Some(w) = counts.iter().position(|&n| n == 0)
    {
        let (role, _) = wanted
            .iter()
            .find(|(_, t)| *t == names[w])
            .expect("every name is wanted");
        return Err(Error::data(
            format!("{} {}", role.flag(), names[w]),
            format!(
                "the topic has 0 messages in {}, so there is no record to write",
                args.path.display()
            ),
        ));
    }
    Ok((series, failure))
}
