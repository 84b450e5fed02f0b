//! gyro-cal: calibration files shown and compared (contract section 9.2).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use gyrocal_cli as cli;
use gyrocal_core::{Error, Result, shown};
use gyrocal_records::{Cell, Format, RecordWriter};

mod diff;
mod export;
mod params;
mod show;

/// Calibration files as a person reads them, and two of them compared.
///
/// `show` gives each part of each file: the gyro's scale factors (and their error in ppm of
/// nominal, for an input in deg/s or rad/s), misalignments in mrad, and its bias as a rate in
/// deg/s and deg/h; the accelerometer's the same with its bias in mg; every other parameter
/// as the file holds it. `diff` gives, parameter by parameter, the change from A to B, its
/// combined standard error and the z-score. Standard errors come from the fit's own figures
/// in the file (a rate test's `stderr`, the thermal and multi-position reports).
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    long_about,
    after_help = "Examples:\n  gyro-cal show testdata/cal/paper-eq2.json\n  gyro-cal diff last-month.json today.json --max-z 4"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Each file's parts as records: file, part, quantity, axis, value, std_err, unit.
    #[command(after_help = "Example:\n  gyro-cal show testdata/cal/paper-eq2.json")]
    Show {
        /// Calibration files (either kind).
        #[arg(value_name = "CAL", required = true)]
        files: Vec<PathBuf>,
        /// Output format.
        #[arg(long, value_name = "csv|ndjson", default_value = "csv", value_parser = cli::format_parser())]
        output: Format,
    },
    /// The change of every parameter from A to B as records: part, parameter, unit, a, b,
    /// change, std_err, z. Exit 0, or 1 with --max-z when a change is larger.
    #[command(after_help = "Example:\n  gyro-cal diff last-month.json today.json --max-z 4")]
    Diff {
        /// The earlier calibration.
        #[arg(value_name = "A")]
        a: PathBuf,
        /// The later one.
        #[arg(value_name = "B")]
        b: PathBuf,
        /// Exit 1 (after the table) when any |z| is larger than Z: a lab's acceptance test.
        #[arg(long, value_name = "Z", value_parser = cli::positive_up_to(1e6))]
        max_z: Option<f64>,
        /// Output format.
        #[arg(long, value_name = "csv|ndjson", default_value = "csv", value_parser = cli::format_parser())]
        output: Format,
    },
    /// A calibration as a flight stack's parameters, on stdout; what the format cannot hold
    /// is stated on stderr as the largest error it leaves over the calibrated range.
    #[command(
        after_help = "Examples:\n  gyro-cal export --to px4 cal.json > gyrocal.params\n  gyro-cal export --to ardupilot --range-dps 500 cal.json > gyrocal.param"
    )]
    Export {
        /// The calibration file.
        #[arg(value_name = "CAL")]
        cal: PathBuf,
        /// The firmware.
        #[arg(long, value_enum)]
        to: export::Firmware,
        /// PX4: `param set` lines for its shell instead of a QGroundControl file.
        #[arg(long)]
        nsh: bool,
        /// For a gyro calibrated in counts: the driver's conversion, rad/s per count.
        #[arg(long, value_name = "RAD_S_PER_COUNT", value_parser = cli::positive_up_to(1e3))]
        sensor_scale: Option<f64>,
        /// The largest rate the calibration covered, deg/s (by default the file's largest
        /// plateau), over which the loss is stated.
        #[arg(long, value_name = "DPS", value_parser = cli::positive_up_to(1e5))]
        range_dps: Option<f64>,
        /// PX4: the sensors' device id, for CAL_GYRO0_ID and CAL_ACC0_ID.
        #[arg(long, value_name = "ID")]
        device_id: Option<i64>,
    },
}

fn main() -> ExitCode {
    cli::run("gyro-cal", || {
        let args: Cli = cli::parse()?;
        match args.cmd {
            Cmd::Show { files, output } => show_main(&files, output),
            Cmd::Diff {
                a,
                b,
                max_z,
                output,
            } => diff_main(&a, &b, max_z, output),
            Cmd::Export {
                cal,
                to,
                nsh,
                sensor_scale,
                range_dps,
                device_id,
            } => {
                let req = export::Request {
                    to,
                    nsh,
                    sensor_scale,
                    range_dps,
                    device_id,
                };
                export_main(&cal, &req)
            }
        }
    })
}

fn export_main(cal: &std::path::Path, req: &export::Request) -> Result<()> {
    let c = cli::files::calibration(cal)?;
    let x = export::export(&c, req)?;
    for n in export::loss_note(&x, req) {
        cli::note(n);
    }
    cli::files::write_stdout(&export::render(&x, req))
}

fn cell(v: Option<f64>) -> Cell<'static> {
    v.map_or(Cell::Missing, Cell::Num)
}

fn show_main(files: &[PathBuf], output: Format) -> Result<()> {
    let cals = files
        .iter()
        .map(|p| cli::files::cal_file(p))
        .collect::<Result<Vec<_>>>()?;
    let columns = [
        "file", "part", "quantity", "axis", "value", "std_err", "unit",
    ];
    let mut out = RecordWriter::stdout(output, &columns, false)?;
    for (path, cal) in files.iter().zip(&cals) {
        let name = path.display().to_string();
        for q in show::quantities(cal) {
            out.write(&[
                Cell::Text(&name),
                Cell::Text(&q.part),
                Cell::Text(&q.quantity),
                Cell::Text(&q.axis),
                Cell::Num(q.value),
                cell(q.std_err),
                Cell::Text(&q.unit),
            ])?;
        }
    }
    out.flush()
}

fn diff_main(
    a: &std::path::Path,
    b: &std::path::Path,
    max_z: Option<f64>,
    output: Format,
) -> Result<()> {
    let (ca, cb) = (cli::files::cal_file(a)?, cli::files::cal_file(b)?);
    let (pa, pb) = (params::of_file(&ca), params::of_file(&cb));
    let (changes, only_a, only_b) = diff::compare(&pa, &pb);
    for (only, path) in [(&only_a, a), (&only_b, b)] {
        for part in only.iter() {
            cli::note(format!(
                "the {part} part is only in {}",
                shown(&path.display().to_string())
            ));
        }
    }
    let columns = [
        "part",
        "parameter",
        "unit",
        "a",
        "b",
        "change",
        "std_err",
        "z",
    ];
    let mut out = RecordWriter::stdout(output, &columns, false)?;
    for c in &changes {
        out.write(&[
            Cell::Text(c.part),
            Cell::Text(&c.name),
            Cell::Text(&c.unit),
            Cell::Num(c.a),
            Cell::Num(c.b),
            Cell::Num(c.change()),
            cell(c.std_err),
            cell(c.z()),
        ])?;
    }
    out.flush()?;
    let Some(limit) = max_z else {
        return Ok(());
    };
    let worst = changes
        .iter()
        .filter_map(|c| c.z().map(|z| (z.abs(), c)))
        .max_by(|x, y| x.0.total_cmp(&y.0));
    match worst {
        Some((z, c)) if z > limit => Err(Error::data(
            format!("{} {}", c.part, c.name),
            format!(
                "changed by {:e} {}, {z:.2} times its combined standard error (--max-z {limit})",
                c.change(),
                c.unit
            ),
        )),
        None => Err(Error::data(
            "--max-z",
            "neither file states standard errors for a parameter both have, so no change can be judged",
        )),
        _ => Ok(()),
    }
}
