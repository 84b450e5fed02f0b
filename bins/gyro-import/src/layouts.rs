//! CSV files in other tools' layouts, told from their header: EuRoC / TUM-VI, x-io's exports
//! (the single file of NGIMU and the Fusion example, x-IMU3's folder), imucal's recordings and
//! pyulog's `ulog2csv` output; any other through a layout file (`--layout FILE`, TOML).
//!
//! A layout names, for each record column, the file's column and its unit, and for the time
//! its column, unit and origin (or a sample rate, for a file without time).

use std::path::{Path, PathBuf};

use gyrocal_core::{Error, Result, shown};
use gyrocal_records::{Stream, StreamOptions};
use serde::Deserialize;

use crate::Role;
use crate::series::Series;

/// Where a column's value comes from: the file's column and its unit.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Column {
    /// The column's name in the file's header.
    pub column: String,
    /// Its unit: `deg/s`, `rad/s`, `g`, `m/s^2`, `mg`, `uT`, `nT`, `T`, `gauss`, `mG`, `degC`,
    /// or `raw` (written as it is: counts, an instrument's own unit).
    pub unit: String,
    /// A factor applied before the unit's conversion (counts to the unit, say); 1 by default.
    #[serde(default)]
    pub scale: Option<f64>,
}

/// The time column of a layout.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Time {
    /// The column's name in the file's header.
    pub column: String,
    /// `s`, `ms`, `us` or `ns`.
    pub unit: String,
    /// `recording` (the file's own clock, the default) or `first` (the first sample is 0).
    #[serde(default)]
    pub origin: Option<String>,
}

/// Which column of a file is which record column (`--layout FILE`).
#[derive(Debug, Clone, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Layout {
    /// A name for messages (the tool whose layout it is).
    #[serde(default)]
    pub name: Option<String>,
    /// The time column; without one, `sample_rate_hz` gives the times.
    #[serde(default)]
    pub time: Option<Time>,
    /// The sample rate of a file without a time column.
    #[serde(default)]
    pub sample_rate_hz: Option<f64>,
    #[allow(missing_docs)]
    #[serde(default)]
    pub gx: Option<Column>,
    #[allow(missing_docs)]
    #[serde(default)]
    pub gy: Option<Column>,
    #[allow(missing_docs)]
    #[serde(default)]
    pub gz: Option<Column>,
    #[allow(missing_docs)]
    #[serde(default)]
    pub ax: Option<Column>,
    #[allow(missing_docs)]
    #[serde(default)]
    pub ay: Option<Column>,
    #[allow(missing_docs)]
    #[serde(default)]
    pub az: Option<Column>,
    #[allow(missing_docs)]
    #[serde(default)]
    pub mx: Option<Column>,
    #[allow(missing_docs)]
    #[serde(default)]
    pub my: Option<Column>,
    #[allow(missing_docs)]
    #[serde(default)]
    pub mz: Option<Column>,
    #[allow(missing_docs)]
    #[serde(default)]
    pub temp: Option<Column>,
}

impl Layout {
    /// The record columns and where each comes from, in the records' order.
    fn columns(&self) -> Vec<(&'static str, &Column)> {
        let all = [
            ("gx", &self.gx),
            ("gy", &self.gy),
            ("gz", &self.gz),
            ("ax", &self.ax),
            ("ay", &self.ay),
            ("az", &self.az),
            ("mx", &self.mx),
            ("my", &self.my),
            ("mz", &self.mz),
            ("temp", &self.temp),
        ];
        all.into_iter()
            .filter_map(|(n, c)| c.as_ref().map(|c| (n, c)))
            .collect()
    }

    /// Reads a layout file.
    pub fn from_file(path: &Path) -> Result<Layout> {
        let (place, text) = gyrocal_core::error::read_named_file(path)?;
        let layout: Layout =
            toml::from_str(&text).map_err(|e| Error::usage(&place, e.to_string()))?;
        layout.check().map_err(|e| Error::usage(&place, e))?;
        Ok(layout)
    }

    /// Units known, axes given in threes, and a time or a rate.
    fn check(&self) -> std::result::Result<(), String> {
        for (name, c) in self.columns() {
            factor(name, &c.unit)?;
            if let Some(s) = c.scale
                && !(s.is_finite() && s != 0.0)
            {
                return Err(format!(
                    "{name}: scale {s} is not a finite, non-zero number"
                ));
            }
        }
        for trio in [["gx", "gy", "gz"], ["ax", "ay", "az"], ["mx", "my", "mz"]] {
            let n = trio
                .iter()
                .filter(|t| self.columns().iter().any(|(c, _)| c == *t))
                .count();
            if n != 0 && n != 3 {
                return Err(format!(
                    "{} must be given all three or none",
                    trio.join(" ")
                ));
            }
        }
        if self.gx.is_none() {
            return Err(
                "the layout gives no gx gy gz (the gyro is what the records are of)".into(),
            );
        }
        match (&self.time, self.sample_rate_hz) {
            (Some(t), _) => {
                time_factor(&t.unit)?;
                match t.origin.as_deref() {
                    None | Some("recording") | Some("first") => Ok(()),
                    Some(o) => Err(format!(
                        "time origin {} is not `recording` or `first`",
                        shown(o)
                    )),
                }
            }
            (None, Some(r)) if r.is_finite() && r > 0.0 => Ok(()),
            (None, Some(r)) => Err(format!("sample_rate_hz {r} is not a positive number")),
            (None, None) => Err("the layout has no [time] and no sample_rate_hz".into()),
        }
    }
}

/// The factor that takes a value in `unit` to the record column's unit (contract section 1).
fn factor(column: &str, unit: &str) -> std::result::Result<f64, String> {
    let f = match (column.chars().next(), unit) {
        (_, "raw") => 1.0,
        (Some('g'), "deg/s") => 1.0,
        (Some('g'), "rad/s") => 180.0 / std::f64::consts::PI,
        (Some('a'), "g") => 1.0,
        (Some('a'), "mg") => 1e-3,
        (Some('a'), "m/s^2" | "m/s/s" | "m s^-2") => 1.0 / crate::STANDARD_GRAVITY,
        (Some('m'), "uT") => 1.0,
        (Some('m'), "nT") => 1e-3,
        (Some('m'), "T") => 1e6,
        (Some('m'), "gauss" | "Gauss" | "G") => 100.0,
        (Some('m'), "mG" | "mGauss" | "milligauss") => 0.1,
        (Some('t'), "degC") => 1.0,
        _ => {
            return Err(format!(
                "{column}: unit {} is not one this column takes",
                shown(unit)
            ));
        }
    };
    Ok(f)
}

/// Nanoseconds per unit of time.
fn time_factor(unit: &str) -> std::result::Result<i64, String> {
    Ok(match unit {
        "s" => 1_000_000_000,
        "ms" => 1_000_000,
        "us" => 1_000,
        "ns" => 1,
        other => return Err(format!("time unit {} is not s, ms, us or ns", shown(other))),
    })
}

fn col(column: &str, unit: &str) -> Option<Column> {
    Some(Column {
        column: column.into(),
        unit: unit.into(),
        scale: None,
    })
}

fn time(column: &str, unit: &str) -> Option<Time> {
    Some(Time {
        column: column.into(),
        unit: unit.into(),
        origin: None,
    })
}

/// A layout of three axes under one pattern (`Gyroscope {} (deg/s)` with X, Y, Z).
fn trio(pattern: &str, axes: [&str; 3], unit: &str) -> [Option<Column>; 3] {
    axes.map(|a| col(&pattern.replace("{}", a), unit))
}

/// The layouts that gyro-import knows by their header, each with the role its file plays.
fn known() -> Vec<(Layout, Role)> {
    let mut out = Vec::new();
    let with = |name: &str,
                t: Option<Time>,
                g: Option<[Option<Column>; 3]>,
                a: Option<[Option<Column>; 3]>| {
        let mut l = Layout {
            name: Some(name.into()),
            time: t,
            ..Layout::default()
        };
        if let Some([x, y, z]) = g {
            (l.gx, l.gy, l.gz) = (x, y, z);
        }
        if let Some([x, y, z]) = a {
            (l.ax, l.ay, l.az) = (x, y, z);
        }
        l
    };
    let xyz = ["x", "y", "z"];
    let big = ["X", "Y", "Z"];
    // EuRoC MAV and TUM-VI: imu0/data.csv.
    out.push((
        with(
            "EuRoC / TUM-VI",
            time("#timestamp [ns]", "ns"),
            Some(trio("w_RS_S_{} [rad s^-1]", xyz, "rad/s")),
            Some(trio("a_RS_S_{} [m s^-2]", xyz, "m/s^2")),
        ),
        Role::Gyro,
    ));
    // x-io: NGIMU's sensors.csv and the Fusion example's file (magnetometer optional, below).
    let mut xio = with(
        "x-io",
        time("Time (s)", "s"),
        Some(trio("Gyroscope {} (deg/s)", big, "deg/s")),
        Some(trio("Accelerometer {} (g)", big, "g")),
    );
    [xio.mx, xio.my, xio.mz] = trio("Magnetometer {} (uT)", big, "uT");
    out.push((xio.clone(), Role::Gyro));
    (xio.mx, xio.my, xio.mz) = (None, None, None);
    out.push((xio, Role::Gyro));
    // x-IMU3's export folder: Inertial.csv, Magnetometer.csv, Temperature.csv.
    out.push((
        with(
            "x-IMU3 Inertial.csv",
            time("Timestamp (us)", "us"),
            Some(trio("Gyroscope {} (deg/s)", big, "deg/s")),
            Some(trio("Accelerometer {} (g)", big, "g")),
        ),
        Role::Gyro,
    ));
    let mut mag = with(
        "x-IMU3 Magnetometer.csv",
        time("Timestamp (us)", "us"),
        None,
        None,
    );
    [mag.mx, mag.my, mag.mz] = trio("{} (a.u.)", big, "raw");
    out.push((mag, Role::Mag));
    let mut temp = with(
        "x-IMU3 Temperature.csv",
        time("Timestamp (us)", "us"),
        None,
        None,
    );
    temp.temp = col("Temperature (degC)", "degC");
    out.push((temp, Role::Temp));
    // imucal's recordings: no time column, so --sample-rate-hz; m/s^2 and deg/s as imucal
    // states its units.
    out.push((
        with(
            "imucal",
            None,
            Some(trio("gyr_{}", xyz, "deg/s")),
            Some(trio("acc_{}", xyz, "m/s^2")),
        ),
        Role::Gyro,
    ));
    // pyulog's ulog2csv: sensor_combined, and sensor_gyro / sensor_accel / sensor_mag.
    out.push((
        with(
            "pyulog sensor_combined",
            time("timestamp", "us"),
            Some(trio("gyro_rad[{}]", ["0", "1", "2"], "rad/s")),
            Some(trio("accelerometer_m_s2[{}]", ["0", "1", "2"], "m/s^2")),
        ),
        Role::Gyro,
    ));
    out
}

/// A pyulog file of one sensor (`timestamp,...,x,y,z,...`): which sensor, from the topic in
/// its name (`log_sensor_gyro_0.csv`) or else from the columns that only one of them has.
fn pyulog_sensor(path: &Path, header: &[String]) -> Option<(Layout, Role)> {
    let has = |n: &str| header.iter().any(|h| h == n);
    if !(has("timestamp") && has("x") && has("y") && has("z")) {
        return None;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let role = if name.contains("sensor_accel") {
        Role::Accel
    } else if name.contains("sensor_mag") {
        Role::Mag
    } else if name.contains("sensor_gyro") {
        Role::Gyro
    } else if has("clip_counter[0]") {
        Role::Accel
    } else if has("samples") {
        Role::Gyro
    } else {
        return None;
    };
    let mut l = Layout {
        name: Some(format!("pyulog {}", role.topic_name())),
        time: time("timestamp", "us"),
        ..Layout::default()
    };
    let axes = ["x", "y", "z"].map(|a| col(a, ""));
    let unit = match role {
        Role::Accel => "m/s^2",
        Role::Mag => "gauss",
        _ => "rad/s",
    };
    let [x, y, z] = axes.map(|c| {
        c.map(|c| Column {
            unit: unit.into(),
            ..c
        })
    });
    match role {
        Role::Accel => (l.ax, l.ay, l.az) = (x, y, z),
        Role::Mag => (l.mx, l.my, l.mz) = (x, y, z),
        _ => (l.gx, l.gy, l.gz) = (x, y, z),
    }
    if role == Role::Gyro && has("temperature") {
        l.temp = col("temperature", "degC");
    }
    Some((l, role))
}

/// The layout of a CSV file from its header: the first known layout whose columns are all
/// there, else `layout` as given.
fn recognise(path: &Path, header: &[String], given: Option<&Layout>) -> Result<(Layout, Role)> {
    if let Some(l) = given {
        return Ok((l.clone(), Role::Gyro));
    }
    let has = |n: &str| header.iter().any(|h| h == n);
    for (l, role) in known() {
        let time_ok = l.time.as_ref().is_none_or(|t| has(&t.column));
        if time_ok && l.columns().iter().all(|(_, c)| has(&c.column)) {
            return Ok((l, role));
        }
    }
    if let Some(found) = pyulog_sensor(path, header) {
        return Ok(found);
    }
    let shown_header: Vec<String> = header.iter().take(12).map(|h| shown(h)).collect();
    Err(Error::usage(
        path.display().to_string(),
        format!(
            "a CSV file in no layout gyro-import knows (its columns: {}); --layout FILE says which column is which",
            shown_header.join(", ")
        ),
    ))
}

/// Reads one CSV file into a series of the columns its layout gives, in the records' units.
/// Returns the series and the role the file plays, with the error that stopped the read if
/// one did after some rows.
pub fn read_csv(
    path: &Path,
    flag: &str,
    given: Option<&Layout>,
    rate_hz: Option<f64>,
    live: Option<gyrocal_records::Format>,
) -> Result<(Series, Role, Option<Error>)> {
    let mut stream = Stream::open(Some(path), &StreamOptions::default())?;
    let header = stream.input_columns().to_vec();
    let (layout, role) = recognise(path, &header, given)?;
    let cols = layout.columns();
    let mut inputs = Vec::with_capacity(cols.len());
    let mut factors = Vec::with_capacity(cols.len());
    for (name, c) in &cols {
        inputs.push(stream.input_col(&c.column).map_err(Error::into_usage)?);
        factors.push(
            factor(name, &c.unit).map_err(|e| Error::usage(path.display().to_string(), e))?
                * c.scale.unwrap_or(1.0),
        );
    }
    let names: Vec<&'static str> = cols.iter().map(|(n, _)| *n).collect();
    // A file that is not the gyro's is never streamed: it is refused or joined.
    let live = live.filter(|_| role == Role::Gyro);
    let mut series = Series::make(
        format!(
            "{flag} {} ({})",
            path.display(),
            layout.name.as_deref().map_or("--layout".into(), shown)
        ),
        &names,
        live,
    )?;
    let clock = match &layout.time {
        Some(t) => Clock::Column(
            stream.input_col(&t.column).map_err(Error::into_usage)?,
            time_factor(&t.unit).map_err(|e| Error::usage(path.display().to_string(), e))?,
            t.origin.as_deref() == Some("first"),
        ),
        None => match rate_hz.or(layout.sample_rate_hz) {
            Some(r) if r.is_finite() && r > 0.0 => Clock::Rate(r),
            _ => {
                return Err(Error::usage(
                    path.display().to_string(),
                    format!(
                        "a {} file has no time column: give its rate with --sample-rate-hz",
                        layout.name.as_deref().map_or("CSV".into(), shown)
                    ),
                ));
            }
        },
    };
    let mut values = vec![0.0; cols.len()];
    let mut first: Option<i64> = None;
    let mut n = 0u64;
    let result = stream.read_each(|row| {
        let t = match clock {
            Clock::Column(c, per, _) => parse_time(row, c, per)?,
            Clock::Rate(r) => (n as f64 / r * 1e9).round() as i64,
        };
        n += 1;
        let t = match clock {
            Clock::Column(_, _, true) => t - *first.get_or_insert(t),
            _ => t,
        };
        for ((v, &c), &f) in values.iter_mut().zip(&inputs).zip(&factors) {
            let raw = row.f64(c)?;
            *v = raw * f;
            if !v.is_finite() {
                return Err(row.column_error(
                    c,
                    format!("{raw:e} is beyond the range of the records' unit"),
                ));
            }
        }
        series.push(t, &values)
    });
    let failure = result.err();
    if let Some(e) = &failure
        && series.is_empty()
        && e.kind() == gyrocal_core::Kind::Usage
    {
        return Err(failure.expect("an error"));
    }
    Ok((series, role, failure))
}

#[derive(Debug, Clone, Copy)]
enum Clock {
    /// The time column, nanoseconds per unit, and whether the first sample is time 0.
    Column(gyrocal_records::Col, i64, bool),
    /// A sample rate, in Hz.
    Rate(f64),
}

/// A time field as nanoseconds: an integer exactly (EuRoC's nanoseconds since 1970 are past
/// what a double holds exactly), a decimal to the nearest nanosecond.
fn parse_time(row: &gyrocal_records::Row<'_>, col: gyrocal_records::Col, per: i64) -> Result<i64> {
    let text = row
        .text(col)?
        .ok_or_else(|| row.column_error(col, "missing value"))?;
    if let Ok(i) = text.trim().parse::<i64>() {
        return i
            .checked_mul(per)
            .ok_or_else(|| row.column_error(col, "a time beyond 292 years of nanoseconds"));
    }
    let v = row.f64(col)? * per as f64;
    if v.abs() >= 9.2e18 {
        return Err(row.column_error(col, "a time beyond 292 years of nanoseconds"));
    }
    Ok(v.round() as i64)
}

/// An x-io export folder: x-IMU3's `Inertial.csv` with `Magnetometer.csv` and
/// `Temperature.csv` beside it when they are there (joined on their timestamps), or NGIMU's
/// `sensors.csv`. Returns the files, the gyro's first; none when the folder is not one.
pub fn xio_folder(dir: &Path) -> Option<Vec<PathBuf>> {
    let file = |n: &str| Some(dir.join(n)).filter(|p| p.is_file());
    if let Some(inertial) = file("Inertial.csv") {
        let mut v = vec![inertial];
        v.extend(file("Magnetometer.csv"));
        v.extend(file("Temperature.csv"));
        return Some(v);
    }
    file("sensors.csv").map(|s| vec![s])
}
