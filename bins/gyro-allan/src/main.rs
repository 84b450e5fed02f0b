//! gyro-allan: Allan deviation of a static recording and the gyro's noise parameters.

mod plot;
mod read;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, ValueEnum};
use gyrocal::allan::{self, Grid, NoiseParams, NoiseReport, Point};
use gyrocal::{Error, Result};
use gyrocal_cli as cli;
use gyrocal_records::{Cell, Format, RecordWriter};

/// Allan deviation of a static gyro recording, and the noise parameters read off it.
///
/// Reads `t gx gy gz` (a file is read with polars' multi-threaded CSV reader; stdin and NDJSON
/// record by record) and writes `tau,adev_gx,adev_gy,adev_gz` with 68.3 % error bars
/// (`lo_gx hi_gx ...`, chi-square with the equivalent degrees of freedom of the noise type the
/// curve's local slope shows: NIST SP 1065, table 5). The overlapping estimator, from the
/// cumulative sum, costs O(N) per tau. With `--accel` the accelerometer's `ax ay az` (g) are
/// analysed the same way, their columns after the gyro's (the figure stays the gyro's).
///
/// Noise parameters per axis, on stderr and with `--params FILE` as JSON (IEEE Std 952 annex
/// C): angle random walk N (slope -1/2 line at tau = 1 s), bias instability B (the minimum over
/// 0.664, and its tau), rate random walk K (slope +1/2 line at tau = 3 s) and quantisation Q
/// (slope -1), N, K and Q from a weighted least-squares fit of the Allan variance with
/// non-negative terms. Also the zero-bias stability for the paper's filter: the deviation at
/// the shortest tau (one sample's scatter), whose square is gyro-kalman's --r.
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    long_about,
    after_help = "Example:\n  gyro-sim static --config testdata/sim/paper.toml --duration 600 | gyro-apply --cal cal.json | gyro-allan --params noise.json --plot allan.svg > allan.csv"
)]
struct Cli {
    /// Input file; `-` or nothing reads stdin.
    #[arg(value_name = "INPUT")]
    input: Option<PathBuf>,

    /// The tau grid.
    #[arg(long, value_enum, default_value_t = GridArg::Octave)]
    grid: GridArg,

    /// Points per decade of a dense log grid (implies --grid dense).
    #[arg(long, value_name = "N")]
    per_decade: Option<u32>,

    /// Use the non-overlapping estimator (the original Allan variance).
    #[arg(long)]
    non_overlapping: bool,

    /// The columns are integrated angle (phase), not rate.
    #[arg(long)]
    phase: bool,

    /// Sampling interval in seconds; by default the median interval of `t`.
    #[arg(long, value_name = "SECONDS", value_parser = cli::positive_up_to(86400.0))]
    tau0: Option<f64>,

    /// The sampling rate, as the other programs take it: the same as `--tau0 1/HZ`.
    #[arg(long, value_name = "HZ", conflicts_with = "tau0", value_parser = cli::positive_up_to(1e6))]
    sample_rate_hz: Option<f64>,

    /// The unit of the rates (for the parameters' derived units).
    #[arg(long, value_enum, alias = "unit", default_value_t = Unit::DegPerS)]
    gyro_unit: Unit,

    /// Write the noise parameters as JSON.
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,

    /// Also analyse the accelerometer's `ax ay az` (g), for its noise density and random
    /// walk: its curves follow the gyro's columns, --params gains an `accel` part and
    /// --imu-yaml Kalibr's accelerometer keys (m/s^2 units).
    #[arg(long)]
    accel: bool,

    /// Write a Kalibr-style imu.yaml (noise densities and random walks in SI units; the
    /// accelerometer's with --accel).
    #[arg(long, value_name = "FILE")]
    imu_yaml: Option<PathBuf>,

    /// Draw the curves with error bars and the fitted lines (SVG).
    #[arg(long, value_name = "FILE.svg")]
    plot: Option<PathBuf>,

    /// Output format of the table.
    #[arg(long, value_parser = cli::format_parser(), default_value = "csv")]
    output: Format,

    /// Print on stderr how long reading and analysing took (for `make bench`).
    #[arg(long)]
    timing: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum GridArg {
    Octave,
    Decade,
    Dense,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Unit {
    #[value(name = "deg/s")]
    DegPerS,
    #[value(name = "rad/s")]
    RadPerS,
    Counts,
}

const AXES: [&str; 3] = ["gx", "gy", "gz"];
const ACCEL_AXES: [&str; 3] = ["ax", "ay", "az"];

fn main() -> ExitCode {
    cli::run("gyro-allan", || {
        let args: Cli = cli::parse()?;
        let grid = grid(&args)?;
        let mut outs = cli::Outputs::new([args.input.as_deref()])?;
        for (flag, path) in [
            ("--params", &args.params),
            ("--imu-yaml", &args.imu_yaml),
            ("--plot", &args.plot),
        ] {
            if let Some(p) = path {
                outs.claim(flag, p)?;
            }
        }
        let started = std::time::Instant::now();
        let names: Vec<&'static str> = if args.accel {
            AXES.iter().chain(&ACCEL_AXES).copied().collect()
        } else {
            AXES.to_vec()
        };
        let data = read::read(args.input.as_deref(), &names)?;
        let read_s = started.elapsed().as_secs_f64();
        if data.axes[0].is_empty() {
            return Err(Error::data(
                data.source.clone(),
                "no records: the input has a header and no sample",
            ));
        }
        let tau0 = match args.tau0.or(args.sample_rate_hz.map(|hz| 1.0 / hz)) {
            Some(t) => t,
            None => data.tau0.ok_or_else(|| Error::data(data.source.clone(), "cannot find the sampling interval from t (fewer than two increasing times); give --tau0 or --sample-rate-hz"))?,
        };
        let n = data.axes[0].len();
        let source = data.source.clone();
        let (curves, params) = analyse(&args, data.axes, &names, &source, tau0, grid)?;
        if args.timing {
            let total = started.elapsed().as_secs_f64();
            cli::note(format!(
                "timing: read {read_s:.3} s, analysis {:.3} s, {n} samples",
                total - read_s
            ));
        }
        write_curves(&args, &names, &curves)?;
        for (a, p) in AXES.iter().zip(&params) {
            cli::note(summary_line(a, p, args.gyro_unit));
        }
        for (a, p) in ACCEL_AXES.iter().zip(params.iter().skip(3)) {
            cli::note(accel_summary_line(a, p));
        }
        for note in short_recording_notes(&params[..3], n as f64 * tau0) {
            cli::note(note);
        }
        let r: Vec<f64> = params[..3]
            .iter()
            .map(|p| p.sample_dev * p.sample_dev)
            .collect();
        cli::note(format!(
            "for gyro-kalman: --r {:e},{:e},{:e}",
            r[0], r[1], r[2]
        ));
        write_files(&args, &mut outs, &source, n, tau0, &curves, &params)?;
        outs.finish()
    })
}

/// The taus the options ask for.
fn grid(args: &Cli) -> Result<Grid> {
    Ok(match (args.per_decade, args.grid) {
        (Some(0), _) => return Err(Error::usage("--per-decade", "must be at least 1")),
        (Some(n), _) => Grid::PerDecade(n),
        (None, GridArg::Octave) => Grid::Octave,
        (None, GridArg::Decade) => Grid::Decade,
        (None, GridArg::Dense) => Grid::PerDecade(10),
    })
}

/// The Allan curve and noise parameters of each axis (named NAMES; samples of SOURCE every
/// TAU0 seconds). The axes at once, one thread each (the work is memory-bound sums over the
/// whole recording); each rate column is turned into phase in place, so no second copy of
/// the recording is made.
fn analyse(
    args: &Cli,
    axes: Vec<Vec<f64>>,
    names: &[&'static str],
    source: &str,
    tau0: f64,
    grid: Grid,
) -> Result<(Vec<Vec<Point>>, Vec<NoiseParams>)> {
    let n = axes[0].len();
    let n_phase = if args.phase { n } else { n + 1 };
    // Too few samples for any tau is refused per axis, by allan::check_samples.
    let factors = allan::factors(n_phase, grid);
    let bar = cli::progress_bar(
        (names.len() * factors.len()) as u64,
        "gyro-allan {bar:40} {pos}/{len} taus",
    );
    let overlapping = !args.non_overlapping;
    let phase_input = args.phase;
    let results: Vec<Result<(Vec<Point>, NoiseParams)>> = std::thread::scope(|scope| {
        let handles: Vec<_> = axes
            .into_iter()
            .zip(names.iter().copied())
            .map(|(mut x, axis)| {
                let (factors, bar) = (&factors, &bar);
                let bad = move |what: String| {
                    Error::data(source.to_string(), format!("axis {axis}: {what}"))
                };
                scope.spawn(move || {
                    allan::check_samples(&x).map_err(bad)?;
                    if !phase_input {
                        allan::phase_in_place(&mut x, tau0);
                    }
                    let raw = allan::deviations(&x, tau0, factors, overlapping, || {
                        if let Some(b) = bar {
                            b.inc(1);
                        }
                    });
                    let points = allan::annotate(&raw, x.len(), tau0, overlapping);
                    let params = allan::noise_params(&points).map_err(bad)?;
                    Ok((points, params))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(Error::data("gyro-allan", "an analysis thread failed")))
            })
            .collect()
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let mut curves: Vec<Vec<Point>> = Vec::with_capacity(names.len());
    let mut params: Vec<NoiseParams> = Vec::with_capacity(names.len());
    for r in results {
        let (c, p) = r?;
        curves.push(c);
        params.push(p);
    }
    Ok((curves, params))
}

/// The curves on stdout: tau, then for the gyro (and the accelerometer after it) each axis's
/// deviation followed by each axis's confidence interval.
fn write_curves(args: &Cli, axes: &[&str], curves: &[Vec<Point>]) -> Result<()> {
    let mut names: Vec<String> = vec!["tau".into()];
    for sensor in axes.chunks(3) {
        names.extend(sensor.iter().map(|a| format!("adev_{a}")));
        for a in sensor {
            names.push(format!("lo_{a}"));
            names.push(format!("hi_{a}"));
        }
    }
    let cols: Vec<&str> = names.iter().map(String::as_str).collect();
    let mut out = RecordWriter::stdout(args.output, &cols, false)?;
    let rows = curves.iter().map(Vec::len).min().unwrap_or(0);
    for i in 0..rows {
        let mut cells = vec![Cell::Num(curves[0][i].tau)];
        for sensor in curves.chunks(3) {
            cells.extend(sensor.iter().map(|c| Cell::Num(c[i].dev)));
            for c in sensor {
                cells.push(Cell::Num(c[i].lo));
                cells.push(Cell::Num(c[i].hi));
            }
        }
        out.write(&cells)?;
    }
    out.flush()
}

/// The files asked for: the noise report (`--params`), Kalibr's IMU YAML (`--imu-yaml`)
/// and the figure (`--plot`).
fn write_files(
    args: &Cli,
    outs: &mut cli::Outputs,
    source: &str,
    n: usize,
    tau0: f64,
    curves: &[Vec<Point>],
    params: &[NoiseParams],
) -> Result<()> {
    let gyro: [NoiseParams; 3] = [params[0], params[1], params[2]];
    let mut report = NoiseReport::new(
        source,
        n,
        tau0,
        unit_name(args.gyro_unit),
        to_dps(args.gyro_unit),
        &gyro,
    );
    if let [ax, ay, az] = params[3..] {
        report = report.with_accel(&[ax, ay, az]);
    }
    if let Some(path) = &args.params {
        outs.write(path, report.to_json_string().as_bytes())?;
    }
    if let Some(path) = &args.imu_yaml {
        outs.write(path, imu_yaml(&report).as_bytes())?;
    }
    if let Some(path) = &args.plot {
        let svg = plot::curves(&curves[..3], &params[..3], unit_name(args.gyro_unit))?;
        outs.write(path, svg.as_bytes())?;
    }
    Ok(())
}

/// What a recording of `span_s` seconds is too short to show, one line per term: the bias
/// instability when the curve still falls at its longest tau (B is then only an upper bound),
/// and the rate random walk when no axis shows its +1/2 slope.
fn short_recording_notes(params: &[NoiseParams], span_s: f64) -> Vec<String> {
    let mut notes = Vec::new();
    let falling: Vec<&str> = AXES
        .iter()
        .zip(params)
        .filter(|(_, p)| p.b_at_longest_tau)
        .map(|(a, _)| *a)
        .collect();
    if !falling.is_empty() {
        notes.push(format!(
            "the recording ({}) is too short for the bias instability of {}: the curve still falls at its longest tau, so B is only an upper bound; record for longer (hours for a MEMS gyro)",
            duration(span_s),
            falling.join(", ")
        ));
    }
    if params.iter().all(|p| p.k.is_none()) {
        notes.push(format!(
            "the recording ({}) is too short to show a rate random walk (K) on any axis",
            duration(span_s)
        ));
    }
    notes
}

/// A span for a person: seconds to the tenth below ten minutes, then minutes, then hours.
fn duration(s: f64) -> String {
    if s < 600.0 {
        format!("{s:.1} s")
    } else if s < 36_000.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

fn unit_name(u: Unit) -> &'static str {
    match u {
        Unit::DegPerS => "deg/s",
        Unit::RadPerS => "rad/s",
        Unit::Counts => "counts",
    }
}

/// Factor from the input unit to deg/s, when it is an angle rate.
fn to_dps(u: Unit) -> Option<f64> {
    match u {
        Unit::DegPerS => Some(1.0),
        Unit::RadPerS => Some(180.0 / std::f64::consts::PI),
        Unit::Counts => None,
    }
}

fn summary_line(axis: &str, p: &NoiseParams, unit: Unit) -> String {
    let u = unit_name(unit);
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4e}"));
    let mut s = format!(
        "{axis}: N {} {u}/sqrt(Hz), B {:.4e} {u} at tau {:.3} s, K {} {u}/sqrt(s), Q {} {u}*s",
        fmt(p.n),
        p.b,
        p.b_tau,
        fmt(p.k),
        fmt(p.q)
    );
    if let Some(f) = to_dps(unit) {
        s += &format!(
            " (ARW {} deg/sqrt(h), bias instability {:.3} deg/h)",
            p.n.map_or("-".to_string(), |n| format!("{:.4}", n * f * 60.0)),
            p.b * f * 3600.0
        );
    }
    s
}

/// Kalibr's imu.yaml: the noise keys of the report, with a head saying where they come from.
fn imu_yaml(report: &NoiseReport) -> String {
    let noise = report.kalibr();
    let head = match (noise.gyro_in_si, report.accel.is_some()) {
        (false, _) => {
            "# Noise from gyro-allan in counts: calibrate first (gyro-apply) for rad/s.\n"
        }
        (true, true) => {
            "# Noise from gyro-allan (the largest of the three axes of each sensor), Kalibr's imu.yaml keys.\n"
        }
        (true, false) => {
            "# Gyroscope noise from gyro-allan (the largest of the three axes), Kalibr's imu.yaml keys.\n# The accelerometer's entries need gyro-allan --accel.\n"
        }
    };
    format!("{head}{}", noise.yaml_lines())
}

/// The accelerometer's line on stderr, in g and in the units its datasheets quote.
fn accel_summary_line(axis: &str, p: &NoiseParams) -> String {
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4e}"));
    // g/sqrt(Hz) * 9.80665 = m/s^2/sqrt(Hz) = m/s/sqrt(s); * 60 = m/s/sqrt(h).
    format!(
        "{axis}: N {} g/sqrt(Hz), B {:.4e} g at tau {:.3} s, K {} g/sqrt(s) (VRW {} m/s/sqrt(h), bias instability {:.4} mg)",
        fmt(p.n),
        p.b,
        p.b_tau,
        fmt(p.k),
        p.n.map_or("-".to_string(), |n| format!("{:.4}", n * 9.80665 * 60.0)),
        p.b * 1e3
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(n: Option<f64>, k: Option<f64>) -> NoiseParams {
        NoiseParams {
            n,
            k,
            q: None,
            b: 0.01,
            b_tau: 1.0,
            min_dev: 0.0066,
            b_at_longest_tau: false,
            sample_dev: 0.1,
            n_interval: None,
            k_interval: None,
        }
    }

    /// Kalibr reads a zero as "no such noise": a term no axis shows must not be written as a
    /// number, and the worst axis that shows it is the one written (in rad/s from deg/s).
    #[test]
    fn imu_yaml_writes_the_worst_axis_and_comments_out_what_is_unmeasured() {
        let p = [
            params(Some(0.01), None),
            params(Some(0.03), None),
            params(None, None),
        ];
        let report = NoiseReport::new("t", 10, 0.005, "deg/s", Some(1.0), &p);
        let y = imu_yaml(&report);
        let n = 0.03 * std::f64::consts::PI / 180.0;
        let line = y
            .lines()
            .find(|l| l.starts_with("gyroscope_noise_density: "))
            .expect("N is written");
        let v: f64 = line
            .trim_start_matches("gyroscope_noise_density: ")
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!((v - n).abs() <= 1e-15 * n, "{line}");
        assert!(
            !y.lines().any(|l| l.starts_with("gyroscope_random_walk")),
            "{y}"
        );
        assert!(y.contains("# gyroscope_random_walk: not measured"), "{y}");
        assert!(y.contains("update_rate: 200.0"), "{y}");
    }
}
