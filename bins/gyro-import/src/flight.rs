//! Flight-controller logs: PX4 ULog and ArduPilot DataFlash, their sensor topics turned into
//! series (contract section 9.1).
//!
//! Both firmwares log the IMU on the vehicle's body axes, forward-right-down (FRD), and
//! their attitude as the rotation from those axes to north-east-down (NED). The records keep
//! the logged axes; the attitude becomes body to east-north-up (ENU), the records' frame, by
//! the fixed rotation that swaps north and east and turns down into up.

use std::collections::{BTreeMap, HashMap};

use gyrocal_core::{Error, Result, shown};
use gyrocal_flightlog::dataflash::{self, DataFlash};
use gyrocal_flightlog::ulog::{self, End, ULog};
use gyrocal_records::{Cell, Format, RecordWriter};
use nalgebra::{Quaternion, UnitQuaternion};

use crate::series::Series;
use crate::{Role, STANDARD_GRAVITY};

/// A source named on the command line: a topic or message type and, optionally, an instance.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Source {
    /// The topic (`sensor_gyro`) or message type (`IMU`).
    pub name: String,
    /// The instance after a colon (`sensor_gyro:1`), when given.
    pub instance: Option<u8>,
}

impl Source {
    /// Parses `NAME` or `NAME:INSTANCE`.
    pub fn parse(flag: &str, text: &str) -> Result<Source> {
        match text.rsplit_once(':') {
            None => Ok(Source {
                name: text.to_string(),
                instance: None,
            }),
            Some((name, i)) => {
                let instance = i.parse().map_err(|_| {
                    Error::usage(
                        flag,
                        format!(
                            "{}: the instance after ':' must be a number 0 to 255",
                            shown(text)
                        ),
                    )
                })?;
                Ok(Source {
                    name: name.to_string(),
                    instance: Some(instance),
                })
            }
        }
    }
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.name, self.instance.unwrap_or(0))
    }
}

/// The records' attitude (body to ENU, scalar first) from a firmware's (body to NED).
pub fn ned_to_enu(q: [f64; 4]) -> [f64; 4] {
    // ENU from NED is the half turn about (north + east) / sqrt 2.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let enu_from_ned = Quaternion::new(0.0, s, s, 0.0);
    let out = enu_from_ned * Quaternion::new(q[0], q[1], q[2], q[3]);
    [out.w, out.i, out.j, out.k]
}

/// The body-to-NED quaternion of roll, pitch and yaw in degrees (the aerospace z-y-x order:
/// nalgebra's Euler angles are the same rotation, `Rz(yaw) Ry(pitch) Rx(roll)`).
pub fn euler_to_quaternion(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let q =
        UnitQuaternion::from_euler_angles(roll.to_radians(), pitch.to_radians(), yaw.to_radians());
    [q.w, q.i, q.j, q.k]
}

/// How one role's values come out of a message: the fields, each value's factor to the
/// records' unit, and whether the values are an attitude (roll, pitch, yaw in degrees or a
/// quaternion) to be turned into ENU.
#[derive(Debug, Clone)]
struct Pick {
    fields: Vec<usize>,
    factors: Vec<f64>,
    columns: Vec<&'static str>,
    attitude: Option<Attitude>,
    /// Values that may be missing (a temperature the driver does not measure is NaN).
    optional_from: usize,
    /// For a ULog topic: its values, which `fields` index.
    ulog: Vec<ulog::Element>,
    /// For a DataFlash message: the instance its messages must have (when the type has an
    /// instance field and the source named the type itself).
    instance: Option<u8>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Attitude {
    Quaternion,
    Euler,
}

impl Default for Pick {
    fn default() -> Self {
        Pick {
            fields: Vec::new(),
            factors: Vec::new(),
            columns: Vec::new(),
            attitude: None,
            optional_from: usize::MAX,
            ulog: Vec::new(),
            instance: None,
        }
    }
}

impl Pick {
    /// The values of one message, in the records' units; `get` gives field `i`'s number.
    fn values(&self, get: impl Fn(usize) -> f64) -> std::result::Result<Vec<f64>, String> {
        let mut v: Vec<f64> = self
            .fields
            .iter()
            .zip(&self.factors)
            .map(|(&i, &f)| get(i) * f)
            .collect();
        for (k, x) in v.iter_mut().enumerate() {
            if !x.is_finite() {
                if k >= self.optional_from {
                    *x = f64::NAN;
                    continue;
                }
                return Err(format!("{} is {}", self.columns[k], get(self.fields[k])));
            }
        }
        match self.attitude {
            Some(Attitude::Quaternion) => Ok(ned_to_enu([v[0], v[1], v[2], v[3]]).to_vec()),
            Some(Attitude::Euler) => Ok(ned_to_enu(euler_to_quaternion(v[0], v[1], v[2])).to_vec()),
            None => Ok(v),
        }
    }
}

/// The fields of a ULog topic that serve `role`, by PX4's names.
fn ulog_pick(role: Role, layout: &ulog::Layout, accel_apart: bool) -> Option<Pick> {
    let elements = layout.elements();
    let idx = |n: &str| elements.iter().position(|e| e.0 == n);
    let three = |base: &str| -> Option<Vec<usize>> {
        (0..3).map(|i| idx(&format!("{base}[{i}]"))).collect()
    };
    let xyz = || -> Option<Vec<usize>> { ["x", "y", "z"].iter().map(|n| idx(n)).collect() };
    let deg = 180.0 / std::f64::consts::PI;
    let g = 1.0 / STANDARD_GRAVITY;
    let mut pick = Pick::default();
    let add = |p: &mut Pick, fields: Vec<usize>, factor: f64, cols: &[&'static str]| {
        p.factors.extend(std::iter::repeat_n(factor, fields.len()));
        p.fields.extend(fields);
        p.columns.extend_from_slice(cols);
    };
    match role {
        Role::Gyro => {
            if let Some(f) = three("gyro_rad") {
                add(&mut pick, f, deg, &["gx", "gy", "gz"]);
                if !accel_apart && let Some(a) = three("accelerometer_m_s2") {
                    add(&mut pick, a, g, &["ax", "ay", "az"]);
                }
            } else {
                add(&mut pick, xyz()?, deg, &["gx", "gy", "gz"]);
            }
            if let Some(t) = idx("temperature") {
                pick.optional_from = pick.fields.len();
                add(&mut pick, vec![t], 1.0, &["temp"]);
            }
        }
        Role::Accel => add(
            &mut pick,
            three("accelerometer_m_s2").or_else(xyz)?,
            g,
            &["ax", "ay", "az"],
        ),
        // PX4 logs the field in gauss; the records take microtesla.
        Role::Mag => add(
            &mut pick,
            three("magnetometer_ga").or_else(xyz)?,
            100.0,
            &["mx", "my", "mz"],
        ),
        Role::Temp => {
            pick.optional_from = 0;
            add(
                &mut pick,
                vec![idx("temperature").or_else(|| idx("baro_temp_celcius"))?],
                1.0,
                &["temp"],
            );
        }
        Role::Attitude => {
            let q: Option<Vec<usize>> = (0..4).map(|i| idx(&format!("q[{i}]"))).collect();
            add(
                &mut pick,
                q?,
                1.0,
                &["ref_q0", "ref_q1", "ref_q2", "ref_q3"],
            );
            pick.attitude = Some(Attitude::Quaternion);
        }
    }
    pick.ulog = elements.into_iter().map(|e| e.1).collect();
    Some(pick)
}

/// What each flag asks of a flight log: its role, its source and the series it fills.
#[derive(Debug)]
pub struct Wanted {
    /// The role.
    pub role: Role,
    /// The source named (or the default).
    pub source: Source,
}

/// The reading of a flight log: its series, and the error that stopped it if one did.
pub type Read = (Vec<Series>, Option<Error>);

fn cut_note(place: &str, at: u64, accept: bool) -> Option<Error> {
    let what = format!(
        "the log ends inside its last message (at offset {at}), as a log cut at power-off does; every whole message was written"
    );
    if accept {
        gyrocal_cli::note(format!("{place}: {what}"));
        None
    } else {
        Some(Error::data(
            format!("{place}: offset {at}"),
            format!("{what} (--accept-cut-end takes such a log as whole)"),
        ))
    }
}

/// Reads the wanted topics of a ULog into series, the gyro's first.
/// With `stream`, the one source's records are written as they are read.
pub fn read_ulog(
    log: &mut ULog,
    place: &str,
    wanted: &[Wanted],
    accept_cut: bool,
    stream: Option<Format>,
) -> Result<Read> {
    let accel_apart = wanted.iter().any(|w| w.role == Role::Accel);
    let mut series: Vec<Option<Series>> = (0..wanted.len()).map(|_| None).collect();
    let mut picks: Vec<Option<Pick>> = vec![None; wanted.len()];
    // Subscription slot to the wanted entries it serves.
    let mut by_slot: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    let mut next_slot = 0usize;
    let mut refused: Option<Error> = None;
    let mut seen: Vec<String> = Vec::new();
    let result = log.read(&mut |event| match event {
        ulog::Event::Subscribe(sub) => {
            let slot = next_slot;
            next_slot += 1;
            seen.push(format!("{}:{}", sub.topic, sub.instance));
            let mut any = false;
            for (k, w) in wanted.iter().enumerate() {
                if w.source.name != sub.topic || w.source.instance.unwrap_or(0) != sub.instance {
                    continue;
                }
                match ulog_pick(w.role, &sub.layout, accel_apart) {
                    Some(p) => {
                        if series[k].is_none() {
                            series[k] = Some(Series::make(
                                format!("{} {}", w.role.flag(), w.source),
                                &p.columns,
                                stream,
                            )?);
                        }
                        picks[k] = Some(p);
                        by_slot.entry(slot).or_default().push(k);
                        any = true;
                    }
                    None => {
                        refused.get_or_insert_with(|| {
                            Error::usage(
                                format!("{} {}", w.role.flag(), w.source),
                                format!(
                                    "topic {} has no fields that give {}",
                                    shown(&sub.topic),
                                    w.role.what()
                                ),
                            )
                        });
                    }
                }
            }
            Ok(any)
        }
        ulog::Event::Data(d) => {
            let t_ns = us_to_ns(d.sub.time_us(d.payload));
            for &k in by_slot.get(&d.slot).into_iter().flatten() {
                let p = picks[k].as_ref().expect("a pick per wanted series");
                let v = p.values(|i| p.ulog[i].value(d.payload)).map_err(|e| {
                    Error::data(
                        format!("{place}: offset {}", d.offset),
                        format!("{} message: {e}", shown(&d.sub.topic)),
                    )
                })?;
                series[k]
                    .as_mut()
                    .expect("a series per pick")
                    .push(t_ns, &v)?;
            }
            Ok(true)
        }
    });
    if let Some(e) = refused {
        return Err(e);
    }
    dropout_note(log, place);
    let failure = match result {
        Ok((_, End::Whole)) => None,
        Ok((_, End::Cut(at))) => cut_note(place, at, accept_cut),
        Err(e) => Some(e),
    };
    finish(wanted, series, seen, failure, place)
}

/// A log's microseconds as the records' nanoseconds (a clock beyond 292 years held at the end).
fn us_to_ns(us: u64) -> i64 {
    i64::try_from(us.saturating_mul(1000)).unwrap_or(i64::MAX)
}

/// Says on stderr when the logger lost messages (its dropout markers).
fn dropout_note(log: &ULog, place: &str) {
    let (n, ms) = log.dropouts();
    if n > 0 {
        gyrocal_cli::note(format!(
            "{place}: the logger records {n} dropout(s), {ms} ms in all: messages were lost there"
        ));
    }
}

/// Every wanted source was found; the series in the order asked.
fn finish(
    wanted: &[Wanted],
    series: Vec<Option<Series>>,
    mut seen: Vec<String>,
    failure: Option<Error>,
    place: &str,
) -> Result<Read> {
    let mut out = Vec::with_capacity(series.len());
    for (w, s) in wanted.iter().zip(series) {
        match s {
            Some(s) => out.push(s),
            None if failure.is_some() => out.push(Series::new(String::new(), w.role.columns())),
            None => {
                seen.sort();
                seen.dedup();
                return Err(Error::usage(
                    format!("{} {}", w.role.flag(), w.source),
                    format!(
                        "no such topic or message in {place}; it has {}",
                        seen.iter().map(|t| shown(t)).collect::<Vec<_>>().join(", ")
                    ),
                ));
            }
        }
    }
    Ok((out, failure))
}

/// The physical factor of a DataFlash field: its FMTU multiplier where the log states one
/// (and the field's type does not already imply it), else `default`.
fn df_factor(mults: &HashMap<u8, f64>, field: &dataflash::Field, default: f64) -> f64 {
    if matches!(field.kind, b'c' | b'C' | b'e' | b'E' | b'L') {
        return 1.0;
    }
    match field.mult.and_then(|m| mults.get(&m)) {
        Some(&m) if m != 0.0 => m,
        _ => default,
    }
}

/// The fields of a DataFlash message type that serve `role`, by ArduPilot's names.
fn df_pick(
    mults: &HashMap<u8, f64>,
    role: Role,
    fmt: &dataflash::Format,
    accel_apart: bool,
) -> Option<Pick> {
    let idx = |n: &str| fmt.fields.iter().position(|f| f.name == n);
    let trio = |a: &str| -> Option<Vec<usize>> {
        ["X", "Y", "Z"]
            .iter()
            .map(|s| idx(&format!("{a}{s}")))
            .collect()
    };
    let mut pick = Pick::default();
    let add =
        |p: &mut Pick, fields: Vec<usize>, to_record: f64, default: f64, cols: &[&'static str]| {
            for &i in &fields {
                p.factors
                    .push(df_factor(mults, &fmt.fields[i], default) * to_record);
            }
            p.fields.extend(fields);
            p.columns.extend_from_slice(cols);
        };
    let deg = 180.0 / std::f64::consts::PI;
    let g = 1.0 / STANDARD_GRAVITY;
    match role {
        Role::Gyro => {
            add(&mut pick, trio("Gyr")?, deg, 1.0, &["gx", "gy", "gz"]);
            if !accel_apart && let Some(a) = trio("Acc") {
                add(&mut pick, a, g, 1.0, &["ax", "ay", "az"]);
            }
            if let Some(t) = idx("T") {
                pick.optional_from = pick.fields.len();
                add(&mut pick, vec![t], 1.0, 1.0, &["temp"]);
            }
        }
        Role::Accel => add(&mut pick, trio("Acc")?, g, 1.0, &["ax", "ay", "az"]),
        // MAG is logged in milligauss: to gauss by FMTU's multiplier (1e-3 where absent), then uT.
        Role::Mag => add(&mut pick, trio("Mag")?, 100.0, 1e-3, &["mx", "my", "mz"]),
        Role::Temp => {
            pick.optional_from = 0;
            add(
                &mut pick,
                vec![idx("T").or_else(|| idx("Temp"))?],
                1.0,
                1.0,
                &["temp"],
            );
        }
        Role::Attitude => {
            let f = vec![idx("Roll")?, idx("Pitch")?, idx("Yaw")?];
            add(
                &mut pick,
                f,
                1.0,
                1.0,
                &["ref_q0", "ref_q1", "ref_q2", "ref_q3"],
            );
            pick.attitude = Some(Attitude::Euler);
        }
    }
    Some(pick)
}

/// Whether message type `name` is what `source` names: the type itself, or for `IMU:N`
/// (N > 0) the `IMU{N+1}` of older logs, which kept each instance in a type of its own.
fn df_matches(source: &Source, name: &str) -> bool {
    source.name == name
        || source
            .instance
            .is_some_and(|i| i > 0 && name == format!("{}{}", source.name, u16::from(i) + 1))
}

/// Reads the wanted message types of a DataFlash log into series, the gyro's first.
pub fn read_dataflash(
    log: &mut DataFlash,
    place: &str,
    wanted: &[Wanted],
    accept_cut: bool,
    stream: Option<Format>,
) -> Result<Read> {
    let accel_apart = wanted.iter().any(|w| w.role == Role::Accel);
    let mut series: Vec<Option<Series>> = (0..wanted.len()).map(|_| None).collect();
    // Per message type: the picks made for it, at its first message (its FMTU is in by then).
    let mut picks: Vec<Option<Vec<(usize, Pick)>>> = vec![None; 256];
    let mut refused: Option<Error> = None;
    let mut seen: Vec<String> = Vec::new();
    let result = log.read(&mut |m| {
        let f = m.format;
        if f.type_id == dataflash::FMT_TYPE {
            // A restated format is picked from again at its next message.
            let restated = f.fields[0].value(m.body) as usize;
            picks[restated.min(255)] = None;
            return Ok(());
        }
        let ty = usize::from(f.type_id);
        if picks[ty].is_none() {
            let mut list = Vec::new();
            if !seen.contains(&f.name) {
                seen.push(f.name.clone());
            }
            for (k, w) in wanted.iter().enumerate() {
                if !df_matches(&w.source, &f.name) {
                    continue;
                }
                match df_pick(m.mults, w.role, f, accel_apart) {
                    Some(mut p) => {
                        p.instance = (f.instance.is_some() && f.name == w.source.name)
                            .then(|| w.source.instance.unwrap_or(0));
                        if series[k].is_none() {
                            series[k] = Some(Series::make(
                                format!("{} {}", w.role.flag(), w.source),
                                &p.columns,
                                stream,
                            )?);
                        }
                        let s = series[k].as_ref().expect("made above");
                        if s.columns != p.columns {
                            return Err(Error::data(
                                format!("{place}: offset {}", m.offset),
                                format!("{} was restated with other fields", shown(&f.name)),
                            ));
                        }
                        list.push((k, p));
                    }
                    None => {
                        refused.get_or_insert_with(|| {
                            Error::usage(
                                format!("{} {}", w.role.flag(), w.source),
                                format!(
                                    "message {} has no fields that give {}",
                                    shown(&f.name),
                                    w.role.what()
                                ),
                            )
                        });
                    }
                }
            }
            picks[ty] = Some(list);
        }
        let inst = f.instance_of(m.body);
        for (k, p) in picks[ty].iter().flatten() {
            if p.instance.is_some_and(|i| i != inst) {
                continue;
            }
            let t_ns = us_to_ns(f.time_us_of(m.body).unwrap_or(0));
            let v = p.values(|i| f.fields[i].value(m.body)).map_err(|e| {
                Error::data(
                    format!("{place}: offset {}", m.offset),
                    format!("{} message: {e}", shown(&f.name)),
                )
            })?;
            series[*k]
                .as_mut()
                .expect("a series per pick")
                .push(t_ns, &v)?;
        }
        Ok(())
    });
    if let Some(e) = refused {
        return Err(e);
    }
    let failure = match result {
        Ok(End::Whole) => None,
        Ok(End::Cut(at)) => cut_note(place, at, accept_cut),
        Err(e) if e.kind() == gyrocal_core::Kind::Usage => return Err(e),
        Err(e) => Some(e),
    };
    finish(wanted, series, seen, failure, place)
}

/// `--list` of a ULog: each topic instance with its message count, rate and span, then the
/// calibration parameters that the log's definitions store.
pub fn list_ulog(log: &mut ULog, place: &str, format: Format, accept_cut: bool) -> Result<()> {
    let mut topics: Vec<(String, u64, Option<u64>, Option<u64>)> = Vec::new();
    let mut device: Vec<Option<f64>> = Vec::new();
    let mut slots: Vec<usize> = Vec::new();
    let result = log.read(&mut |event| match event {
        ulog::Event::Subscribe(sub) => {
            let name = format!("{}:{}", sub.topic, sub.instance);
            let k = topics.iter().position(|t| t.0 == name).unwrap_or_else(|| {
                topics.push((name, 0, None, None));
                device.push(None);
                topics.len() - 1
            });
            slots.push(k);
            Ok(true)
        }
        ulog::Event::Data(d) => {
            let t = d.sub.time_us(d.payload);
            let k = slots[d.slot];
            if device[k].is_none() {
                device[k] = d.sub.layout.field("device_id").map(|f| f.value(d.payload));
            }
            let e = &mut topics[k];
            e.1 += 1;
            e.2 = Some(e.2.map_or(t, |a| a.min(t)));
            e.3 = Some(e.3.map_or(t, |b| b.max(t)));
            Ok(true)
        }
    });
    let failure = match result {
        Ok((_, End::Whole)) => None,
        Ok((_, End::Cut(at))) => cut_note(place, at, accept_cut),
        Err(e) => Some(e),
    };
    let params: Vec<(String, f64)> = log
        .parameters()
        .iter()
        .filter(|p| {
            ["CAL_", "TC_", "SENS_BOARD_"]
                .iter()
                .any(|s| p.name.starts_with(s))
        })
        .map(|p| (p.name.clone(), p.value))
        .collect();
    dropout_note(log, place);
    write_list(format, "ulog topic", &topics, &device, &params)?;
    failure.map_or(Ok(()), Err)
}

/// `--list` of a DataFlash log: each message type and instance, then the calibration
/// parameters (`INS_*`, `COMPASS_*`) at their last logged value.
pub fn list_dataflash(
    log: &mut DataFlash,
    place: &str,
    format: Format,
    accept_cut: bool,
) -> Result<()> {
    let mut topics: Vec<(String, u64, Option<u64>, Option<u64>)> = Vec::new();
    let mut index: HashMap<(u8, u8), usize> = HashMap::new();
    let mut params: Vec<(String, f64)> = Vec::new();
    let result = log.read(&mut |m| {
        let f = m.format;
        if f.name == "PARM"
            && let (Some(n), Some(v)) = (f.field("Name"), f.field("Value"))
        {
            let name = n.text(m.body);
            if name.starts_with("INS_") || name.starts_with("COMPASS_") {
                let v = v.value(m.body);
                match params.iter_mut().find(|p| p.0 == name) {
                    Some(p) => p.1 = v,
                    None => params.push((name, v)),
                }
            }
        }
        if f.type_id == dataflash::FMT_TYPE {
            // A type stated again may take another name: its rows start anew.
            let restated = f.fields[0].value(m.body) as u8;
            index.retain(|(t, _), _| *t != restated);
        }
        let inst = f.instance_of(m.body);
        let k = *index.entry((f.type_id, inst)).or_insert_with(|| {
            topics.push((format!("{}:{inst}", f.name), 0, None, None));
            topics.len() - 1
        });
        let t = f.time_us_of(m.body);
        let e = &mut topics[k];
        e.1 += 1;
        if let Some(t) = t {
            e.2 = Some(e.2.map_or(t, |a| a.min(t)));
            e.3 = Some(e.3.map_or(t, |b| b.max(t)));
        }
        Ok(())
    });
    let failure = match result {
        Ok(End::Whole) => None,
        Ok(End::Cut(at)) => cut_note(place, at, accept_cut),
        Err(e) => Some(e),
    };
    write_list(format, "dataflash message", &topics, &[], &params)?;
    failure.map_or(Ok(()), Err)
}

/// The list as records; a topic's `value` is its device id where its messages carry one.
fn write_list(
    format: Format,
    kind: &str,
    topics: &[(String, u64, Option<u64>, Option<u64>)],
    device: &[Option<f64>],
    params: &[(String, f64)],
) -> Result<()> {
    let mut out = RecordWriter::stdout(
        format,
        &[
            "topic", "type", "messages", "rate_hz", "start_s", "end_s", "value",
        ],
        false,
    )?;
    for (k, (name, n, first, last)) in topics.iter().enumerate() {
        let span = first.zip(*last);
        let rate = span
            .filter(|&(a, b)| b > a && *n >= 2)
            .map(|(a, b)| (*n - 1) as f64 / ((b - a) as f64 / 1e6));
        let cell = |v: Option<f64>| v.map_or(Cell::Missing, Cell::Num);
        out.write(&[
            Cell::Text(name),
            Cell::Text(kind),
            Cell::Int(i64::try_from(*n).unwrap_or(i64::MAX)),
            cell(rate),
            cell(span.map(|s| s.0 as f64 / 1e6)),
            cell(span.map(|s| s.1 as f64 / 1e6)),
            // Device ids are integers (bus, address and driver packed).
            device
                .get(k)
                .copied()
                .flatten()
                .map_or(Cell::Missing, |v| Cell::Int(v as i64)),
        ])?;
    }
    for (name, v) in params {
        out.write(&[
            Cell::Text(name),
            Cell::Text("parameter"),
            Cell::Missing,
            Cell::Missing,
            Cell::Missing,
            Cell::Missing,
            Cell::Num(*v),
        ])?;
    }
    out.flush()
}
