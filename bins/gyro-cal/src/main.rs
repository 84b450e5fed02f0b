//! gyro-cal: calibration files shown and compared (contract section 9.2).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use gyrocal_cli as cli;
use gyrocal_core::{Error, Result, shown};
use gyrocal_records::{Cell, Format, RecordWriter};

mod diff;
mod export;
mod formats;
mod vio;

use gyrocal::{params, readings as show};

/// Calibration files as a person reads them, compared, and taken to and from other systems.
///
/// `show` gives each part of each file: the gyro's scale factors (and their error in ppm of
/// nominal, for an input in deg/s or rad/s), misalignments in mrad, and its bias as a rate in
/// deg/s and deg/h; the accelerometer's the same with its bias in mg; every other parameter
/// as the file holds it. `diff` gives, parameter by parameter, the change from A to B, its
/// combined standard error and the z-score. Standard errors come from the fit's own figures
/// in the file (a rate test's `stderr`, the thermal and multi-position reports). `export`
/// writes PX4's, ArduPilot's, Kalibr's, OpenVINS's or imu_tk's parameters, stating on stderr
/// what the format cannot hold; `import` reads them (and imucal's JSON) back.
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
        after_help = "Examples:\n  gyro-cal export --to px4 cal.json > gyrocal.params\n  gyro-cal export --to ardupilot --range-dps 500 cal.json > gyrocal.param\n  gyro-cal export --to openvins --noise noise.json cal.json > kalibr_imu_chain.yaml"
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
        #[arg(long, value_name = "ID", conflicts_with = "ids_from")]
        device_id: Option<i64>,
        /// PX4: take CAL_GYRO0_ID, CAL_ACC0_ID and CAL_MAG0_ID from this flight log's
        /// parameters (the sensors the vehicle holds in slot 0, where the export writes).
        #[arg(long, value_name = "LOG.ulg")]
        ids_from: Option<PathBuf>,
        /// The magnetometer's raw unit (uT, gauss or mG), for a file whose `mag` part does
        /// not state it (gyro-magfit --mag-unit writes it).
        #[arg(long, value_name = "UNIT")]
        mag_unit: Option<String>,
        /// For a format of several files (imu_tk): the folder they are written into.
        #[arg(long, value_name = "DIR", required_if_eq("to", "imu_tk"))]
        out_dir: Option<PathBuf>,
        /// Kalibr and OpenVINS: gyro-allan's noise report (`--params`, with `--accel`) of the
        /// corrected recording.
        #[arg(long, value_name = "FILE", required_if_eq_any([("to", "kalibr"), ("to", "openvins")]))]
        noise: Option<PathBuf>,
        /// Kalibr and OpenVINS: the IMU's topic.
        #[arg(long, value_name = "TOPIC", default_value = "/imu0")]
        rostopic: String,
    },
    /// Another system's calibration read back into a calibration file, on stdout: PX4's or
    /// ArduPilot's parameter file, imu_tk's gyro.calib (and acc.calib; told apart by their
    /// names, else in that order), OpenVINS's kalibr_imu_chain.yaml or imucal's JSON.
    #[command(
        after_help = "Examples:\n  gyro-cal import --from px4 vehicle.params > firmware.json\n  gyro-cal import --from imu_tk gyro.calib acc.calib --gyro-unit counts > imu_tk.json"
    )]
    Import {
        /// The format.
        #[arg(long, value_enum)]
        from: export::Firmware,
        /// The files.
        #[arg(value_name = "FILE", required = true)]
        files: Vec<PathBuf>,
        /// imu_tk: the unit of the raw gyro readings its files were fitted to.
        #[arg(long, value_name = "UNIT", default_value = "counts")]
        gyro_unit: String,
        /// PX4 and ArduPilot: the strength of the corrected magnetic field (gauss for PX4,
        /// milligauss for ArduPilot), which a calibration's mag part holds and the
        /// firmwares do not; without it their magnetometer parameters are left out.
        #[arg(long, value_name = "STRENGTH", value_parser = cli::positive_up_to(1e6))]
        mag_field: Option<f64>,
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
                ids_from,
                mag_unit,
                out_dir,
                noise,
                rostopic,
            } => {
                match to {
                    export::Firmware::ImuTk => return imu_tk_main(&cal, out_dir.as_deref()),
                    export::Firmware::Kalibr | export::Firmware::Openvins => {
                        return vio_main(&cal, to, noise.as_deref(), &rostopic, sensor_scale);
                    }
                    export::Firmware::Imucal => {
                        return Err(Error::usage(
                            "--to imucal",
                            "imucal's files are read (import --from imucal), not written",
                        ));
                    }
                    _ => {}
                }
                let ids = match &ids_from {
                    Some(log) => ulog_ids(log, to)?,
                    None => export::Ids::same(device_id),
                };
                let req = export::Request {
                    to,
                    nsh,
                    sensor_scale,
                    range_dps,
                    ids,
                    mag_unit,
                };
                export_main(&cal, &req)
            }
            Cmd::Import {
                from,
                files,
                gyro_unit,
                mag_field,
            } => import_main(from, &files, &gyro_unit, mag_field),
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

fn imu_tk_main(cal: &std::path::Path, out_dir: Option<&std::path::Path>) -> Result<()> {
    let c = cli::files::calibration(cal)?;
    let dir = out_dir
        .ok_or_else(|| Error::usage("--out-dir", "imu_tk writes two files: give the folder"))?;
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::io(dir.display().to_string(), e).into_usage())?;
    let mut outs = cli::Outputs::new([Some(cal)])?;
    let place = cal.display().to_string();
    let (t, k, b) = formats::imu_tk_split(&c.matrix, &c.bias, formats::IMU_TK_GYRO, &place)?;
    let gyro = dir.join("gyro.calib");
    outs.claim("--out-dir", &gyro)?;
    outs.write(&gyro, formats::imu_tk_text(&t, &k, &b).as_bytes())?;
    if let Some(a) = &c.accel {
        let (t, k, b) = formats::imu_tk_split(&a.matrix, &a.bias, formats::IMU_TK_ACCEL, &place)?;
        let acc = dir.join("acc.calib");
        outs.claim("--out-dir", &acc)?;
        outs.write(&acc, formats::imu_tk_text(&t, &k, &b).as_bytes())?;
    }
    if c.temperature.is_some() || c.mag.is_some() || c.g_sensitivity.is_some() {
        cli::note(
            "imu_tk holds no temperature, magnetometer or g-sensitivity part: they are not in its files",
        );
    }
    outs.finish()
}

/// The slot-0 sensor ids a PX4 flight log's parameters hold.
fn ulog_ids(log: &std::path::Path, to: export::Firmware) -> Result<export::Ids> {
    if to != export::Firmware::Px4 {
        return Err(Error::usage("--ids-from", "the _ID parameters are PX4's"));
    }
    let ulog = gyrocal_flightlog::ulog::ULog::open(log)?;
    let get = |n: &str| {
        ulog.parameters()
            .iter()
            .find(|p| p.name == n && p.integer)
            .map(|p| p.value as i64)
            .filter(|v| *v != 0)
    };
    let ids = export::Ids {
        gyro: get("CAL_GYRO0_ID"),
        accel: get("CAL_ACC0_ID"),
        mag: get("CAL_MAG0_ID"),
    };
    if ids.gyro.is_none() {
        return Err(Error::usage(
            log.display().to_string(),
            "the log's parameters hold no CAL_GYRO0_ID (or it is 0): no sensor is in slot 0",
        ));
    }
    Ok(ids)
}

fn vio_main(
    cal: &std::path::Path,
    to: export::Firmware,
    noise: Option<&std::path::Path>,
    rostopic: &str,
    sensor_scale: Option<f64>,
) -> Result<()> {
    vio::check_topic(rostopic)?;
    let c = cli::files::calibration(cal)?;
    let path = noise.ok_or_else(|| {
        Error::usage(
            "--noise",
            "Kalibr's and OpenVINS's files hold the noise: give gyro-allan's report",
        )
    })?;
    let report = cli::files::noise_report(path)?;
    let n = vio::noise(&report, &path.display().to_string())?;
    let to_rad = export::gyro_to_rad(&c, sensor_scale)?;
    let openvins = to == export::Firmware::Openvins;
    let text = if openvins {
        let x = vio::intrinsics(&c, to_rad, &cal.display().to_string())?;
        vio::openvins_yaml(&n, rostopic, &x)
    } else {
        vio::kalibr_yaml(&n, rostopic)
    };
    for note in vio::notes(&c, &n, openvins, to_rad) {
        cli::note(note);
    }
    cli::files::write_stdout(&text)
}

fn import_main(
    from: export::Firmware,
    files: &[PathBuf],
    gyro_unit: &str,
    mag_field: Option<f64>,
) -> Result<()> {
    let cal = match from {
        export::Firmware::ImuTk => {
            let named = |word: &str| {
                files.iter().find(|p| {
                    p.file_name()
                        .is_some_and(|n| n.to_string_lossy().contains(word))
                })
            };
            let (gyro, accel) = match (named("gyro"), named("acc")) {
                (Some(g), a) => (g, a),
                (None, _) => (&files[0], files.get(1)),
            };
            if files.len() > 2 {
                return Err(Error::usage_msg(
                    "imu_tk has two files: gyro.calib and acc.calib",
                ));
            }
            formats::from_imu_tk_files(gyro, accel.map(PathBuf::as_path), gyro_unit)?
        }
        export::Firmware::Kalibr => {
            return Err(Error::usage_msg(
                "Kalibr's imu.yaml holds only noise, no calibration: there is nothing to import",
            ));
        }
        export::Firmware::Imucal => {
            if files.len() != 1 {
                return Err(Error::usage_msg("an imucal calibration is one file"));
            }
            let (place, text) = gyrocal_core::error::read_named_file(&files[0])?;
            formats::from_imucal(&text, &place)?
        }
        export::Firmware::Openvins => {
            if files.len() != 1 {
                return Err(Error::usage_msg("OpenVINS's intrinsics are one file"));
            }
            let (place, text) = gyrocal_core::error::read_named_file(&files[0])?;
            vio::from_openvins(&text, &place)?
        }
        fw => {
            if files.len() != 1 {
                return Err(Error::usage_msg("a firmware's parameters are one file"));
            }
            let (place, text) = gyrocal_core::error::read_named_file(&files[0])?;
            let params = formats::read_params(&text, &place)?;
            formats::from_firmware(&params, fw, mag_field, &place)?
        }
    };
    cli::files::write_stdout(&cal.to_json_string())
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
