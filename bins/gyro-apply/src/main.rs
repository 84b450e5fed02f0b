//! gyro-apply: corrects gyro rates with a calibration file.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use gyrocal::cal::Calibration;
use gyrocal::{Error, Result};
use gyrocal_cli::{self as cli, IoArgs};
use gyrocal_records::Stream;

/// Correct gyro rates with a calibration: w_b = M^-1 (w_g - w_0).
///
/// Reads records with `gx gy gz` in the calibration's input unit and writes them back with
/// `gx gy gz` replaced by the body rates in deg/s; every other column passes through. When the
/// file has an accelerometer part, `ax ay az` are corrected too (a = A^-1 (a_raw - a_0)); when it
/// has a g-sensitivity, `ax ay az` are required and w_b = M^-1 (w_g - w_0 - G a).
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    after_help = "Example:\n  gyro-capture --port /dev/ttyUSB0 | gyro-apply --cal cal.json | gyro-attitude"
)]
struct Cli {
    /// Calibration file (JSON, contract section 2), as written by gyro-fitk.
    #[arg(long, value_name = "FILE")]
    cal: PathBuf,

    /// The unit the input's rates are in; refused if the calibration expects another.
    #[arg(long, value_name = "UNIT")]
    input_unit: Option<String>,

    #[command(flatten)]
    io: IoArgs,
}

fn main() -> ExitCode {
    cli::run("gyro-apply", || {
        let args: Cli = cli::parse()?;
        let cal = Calibration::load(&args.cal)?;
        if let Some(unit) = &args.input_unit
            && unit != &cal.input_unit
        {
            return Err(Error::usage(
                args.cal.display().to_string(),
                format!(
                    "input_unit: the file expects {:?}, the input is in {unit:?}",
                    cal.input_unit
                ),
            ));
        }
        let mut s = Stream::open(args.io.input.as_deref(), &(&args.io).into())?;
        let g = [s.input_col("gx")?, s.input_col("gy")?, s.input_col("gz")?];
        let needs_accel = cal.accel.is_some() || cal.g_sensitivity.is_some();
        let a = if needs_accel {
            Some([s.input_col("ax")?, s.input_col("ay")?, s.input_col("az")?])
        } else {
            None
        };
        let summary = s.for_each(|row| -> Result<()> {
            let w_g = [row.f64(g[0])?, row.f64(g[1])?, row.f64(g[2])?];
            let mut accel = None;
            if let Some(a) = a {
                let mut v = [row.f64(a[0])?, row.f64(a[1])?, row.f64(a[2])?];
                if let Some(model) = &cal.accel {
                    v = model.correct(v);
                    for (c, x) in a.iter().zip(v) {
                        row.set(*c, x);
                    }
                }
                accel = Some(v);
            }
            for (c, x) in g.iter().zip(cal.correct_gyro(w_g, accel)) {
                row.set(*c, x);
            }
            Ok(())
        })?;
        cli::report_skipped(&summary);
        Ok(())
    })
}
