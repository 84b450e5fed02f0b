//! gyro-apply: corrects gyro rates with a calibration file.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use gyrocal::cal::{CalFile, Calibration, MagModel};
use gyrocal::{Error, Result};
use gyrocal_cli::{self as cli, IoArgs};
use gyrocal_records::{Repeat, Stream};

/// Correct gyro rates with a calibration: w_b = M^-1 (w_g - w_0).
///
/// Reads records with `gx gy gz` in the calibration's input unit and writes them back with
/// `gx gy gz` replaced by the body rates in deg/s; every other column passes through. When the
/// file has an accelerometer part, `ax ay az` are corrected too (a = A^-1 (a_raw - a_0)); when it
/// has a g-sensitivity, `ax ay az` are required and w_b = M^-1 (w_g - w_0 - G a). A
/// magnetometer part (from gyro-magfit) corrects `mx my mz`: m = S^-1 (m_raw - b_m). A
/// temperature part (from gyro-fitk thermal) takes each record's bias at its `temp` (deg C,
/// required then): w_0(T) = w_0 + sum_k c_k (clamp(T) - T_ref)^k.
///
/// `--cal` may be given more than once (a gyro file and a magnetometer file, say): every part
/// of every file is applied, in one pass. The same part in two files is refused.
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    after_help = "Examples:\n  gyro-capture --port /dev/ttyUSB0 | gyro-apply --cal cal.json | gyro-attitude\n  gyro-apply --cal cal.json --cal mag.json run.csv | gyro-attitude --fusion"
)]
struct Cli {
    /// Calibration file (JSON, contract section 2), as written by gyro-fitk or gyro-magfit;
    /// more than one may be given.
    #[arg(long, value_name = "FILE", required = true)]
    cal: Vec<PathBuf>,

    /// The unit the input's rates are in; refused if the calibration expects another.
    #[arg(long, value_name = "UNIT", alias = "input-unit")]
    gyro_unit: Option<String>,

    #[command(flatten)]
    io: IoArgs,
}

/// The parts of all the files, each from at most one of them.
struct Parts {
    gyro: Option<(Calibration, String)>,
    mag: Option<(MagModel, String)>,
}

fn load(paths: &[PathBuf]) -> Result<Parts> {
    let mut parts = Parts {
        gyro: None,
        mag: None,
    };
    for path in paths {
        let name = path.display().to_string();
        let file = cli::files::cal_file(path)?;
        let twice = |part: &str, first: &str| {
            Error::usage(
                &name,
                format!("holds the {part} part, which {first} holds too: give each part once"),
            )
        };
        if let Some(m) = file.mag().cloned() {
            if let Some((_, first)) = &parts.mag {
                return Err(twice("magnetometer", first));
            }
            parts.mag = Some((m, name.clone()));
        }
        if let CalFile::Gyro(cal) = file {
            if let Some((_, first)) = &parts.gyro {
                return Err(twice("gyro", first));
            }
            parts.gyro = Some((*cal, name));
        }
    }
    Ok(parts)
}

fn main() -> ExitCode {
    cli::run("gyro-apply", || {
        let args: Cli = cli::parse()?;
        let parts = load(&args.cal)?;
        if let (Some(unit), Some((cal, name))) = (&args.gyro_unit, &parts.gyro)
            && unit != &cal.input_unit
        {
            return Err(Error::usage(
                name,
                format!(
                    "input_unit: the file expects {:?}, the input is in {unit:?}",
                    cal.input_unit
                ),
            ));
        }
        let cal = parts.gyro.map(|(c, _)| c);
        let mag = parts.mag.map(|(m, _)| m);
        let mut s = Stream::open(args.io.input.as_deref(), &(&args.io).into())?;
        let g = cal
            .as_ref()
            .map(|_| s.input_cols(["gx", "gy", "gz"]))
            .transpose()?;
        let needs_accel = cal
            .as_ref()
            .is_some_and(|c| c.accel.is_some() || c.g_sensitivity.is_some());
        let a = needs_accel
            .then(|| s.input_cols(["ax", "ay", "az"]))
            .transpose()?;
        let m = mag
            .as_ref()
            .map(|_| s.input_cols(["mx", "my", "mz"]))
            .transpose()?;
        let temp = cal
            .as_ref()
            .is_some_and(|c| {
                c.temperature.is_some() || c.accel.as_ref().is_some_and(|a| a.temperature.is_some())
            })
            .then(|| s.input_col("temp"))
            .transpose()?;
        // A magnetometer is often read more slowly than the gyro: a reading repeated from the
        // last record is corrected once.
        let mut last_mag = Repeat::default();
        let summary = s.for_each(|row| -> Result<()> {
            if let (Some(model), Some(m)) = (&mag, m) {
                let v = row.f64s_or_repeat(m, &mut last_mag, |raw| model.correct(raw))?;
                for (c, x) in m.iter().zip(v) {
                    row.set(*c, x);
                }
            }
            let (Some(cal), Some(g)) = (&cal, g) else {
                return Ok(());
            };
            let w_g = [row.f64(g[0])?, row.f64(g[1])?, row.f64(g[2])?];
            let temp_c = temp.map(|c| row.f64(c)).transpose()?;
            let mut accel = None;
            if let Some(a) = a {
                let mut v = [row.f64(a[0])?, row.f64(a[1])?, row.f64(a[2])?];
                if let Some(model) = &cal.accel {
                    v = model.correct_at(v, temp_c);
                    for (c, x) in a.iter().zip(v) {
                        row.set(*c, x);
                    }
                }
                accel = Some(v);
            }
            for (c, x) in g.iter().zip(cal.correct_gyro_at(w_g, accel, temp_c)) {
                row.set(*c, x);
            }
            Ok(())
        })?;
        cli::report_skipped(&summary);
        Ok(())
    })
}
