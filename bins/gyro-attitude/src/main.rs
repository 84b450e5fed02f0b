//! gyro-attitude: attitude from gyro rates by quaternion update (Cao & Zhang, section 3).

use std::process::ExitCode;

use clap::{Parser, ValueEnum};
use gyrocal::attitude::{
    InitWindow, Integrator, Method, RestLimits, compass_deg, euler_deg, from_euler,
};
use gyrocal::{Error, Result};
use gyrocal_cli::{self as cli, IoArgs, Triple};
use gyrocal_records::Stream;
use nalgebra::Quaternion;

/// Attitude from gyro rates: quaternion update (eq. 3 to 7) and Euler angles (eq. 8).
///
/// The initial attitude comes from the mean of `ax ay az` and `mx my mz` over the first
/// `--init-s` seconds, with the instrument at rest: pitch and roll from gravity, heading from the
/// tilt-compensated field, in East-North-Up (level with body y pointing north is zero). The
/// program refuses to start when the instrument moves during that window (a sample more than
/// 2 deg, accelerometer, or 5 deg, magnetometer, from the window's mean) or a vector is near
/// zero. `--init` gives the attitude outright instead.
///
/// The rates `gx gy gz` are integrated as given, so correct them first (gyro-apply,
/// gyro-kalman); dt comes from `t`. Time must increase; a gap longer than `--max-gap-s`
/// (default: ten times the median sampling interval of the first records) is an error. A live
/// capture stamps `t` when bytes arrive, so frames that arrive together share one `t`: for it,
/// `--rate-hz` integrates with the instrument's fixed interval instead (`t` may then repeat
/// but not go back, and the gap check, by default 10 intervals, still reads it).
///
/// Appends `q0 q1 q2 q3` (body to ENU, scalar first) and `pitch roll heading` in degrees:
/// pitch about x in [-90, 90], roll about y and heading about z in (-180, 180]. As eq. (8)
/// defines it, heading grows counter-clockwise about Up (towards west); `--compass` adds a
/// `compass` column, clockwise from north in [0, 360). Within 1e-9 of pitch = +-90 deg, where
/// roll and heading are not separable, roll is reported as 0 and heading carries the rotation.
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    long_about,
    after_help = "Example:\n  gyro-capture --port /dev/ttyUSB0 | gyro-apply --cal cal.json | gyro-attitude --method coning --compass"
)]
struct Cli {
    /// Update method: `first-order` is eq. (6), `exact` eq. (5), `coning` the two-sample
    /// update with the coning correction (for vibrating mounts).
    #[arg(long, value_enum, default_value_t = MethodArg::Exact)]
    method: MethodArg,

    /// With `--method first-order`, leave out the renormalisation (as the paper does).
    #[arg(long)]
    no_normalize: bool,

    /// Unit of `gx gy gz`.
    #[arg(long, value_enum, default_value_t = GyroUnit::DegPerS)]
    gyro_unit: GyroUnit,

    /// Seconds at the start, at rest, whose accelerometer and magnetometer means give the
    /// initial attitude.
    #[arg(long, value_name = "SECONDS", default_value_t = 2.0, value_parser = cli::positive)]
    init_s: f64,

    /// Initial attitude given outright, `pitch,roll,heading` in degrees (eq. 8's angles).
    #[arg(long, value_name = "P,R,H", allow_hyphen_values = true)]
    init: Option<Triple>,

    /// Magnetic declination in degrees, east of true north positive.
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 0.0,
        allow_hyphen_values = true,
        value_parser = cli::finite
    )]
    declination_deg: f64,

    /// Longest allowed interval between records, in seconds.
    #[arg(long, value_name = "SECONDS", value_parser = cli::positive)]
    max_gap_s: Option<f64>,

    /// Integrate with a fixed interval of 1/HZ seconds (the instrument's sampling rate)
    /// rather than the differences of `t`.
    #[arg(long, value_name = "HZ", value_parser = cli::positive)]
    rate_hz: Option<f64>,

    /// Add a `compass` column: heading clockwise from north, in [0, 360).
    #[arg(long)]
    compass: bool,

    #[command(flatten)]
    io: IoArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum MethodArg {
    FirstOrder,
    Exact,
    Coning,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum GyroUnit {
    #[value(name = "deg/s")]
    DegPerS,
    #[value(name = "rad/s")]
    RadPerS,
}

/// Records looked at to find the nominal sampling interval when no --init-s window is used.
const PERIOD_RECORDS: usize = 17;

fn main() -> ExitCode {
    cli::run("gyro-attitude", || {
        let args: Cli = cli::parse()?;
        let method = match args.method {
            MethodArg::FirstOrder => Method::FirstOrder {
                normalize: !args.no_normalize,
            },
            MethodArg::Exact => Method::Exact,
            MethodArg::Coning => Method::Coning,
        };
        let to_rad = match args.gyro_unit {
            GyroUnit::DegPerS => std::f64::consts::PI / 180.0,
            GyroUnit::RadPerS => 1.0,
        };

        let mut s = Stream::open(args.io.input.as_deref(), &(&args.io).into())?;
        let t = s.input_col("t")?;
        let g = [s.input_col("gx")?, s.input_col("gy")?, s.input_col("gz")?];

        // Look ahead: the rest window (for the initial attitude) or a few records (for the
        // sampling interval). Both are bounded, so memory stays constant.
        let mut times = Vec::new();
        let q0 = if let Some(Triple([p, r, h])) = args.init {
            // The sampling interval is needed only for the default --max-gap-s; given one
            // (or --rate-hz), nothing is held back and a live stream's first record goes out
            // at once.
            if args.max_gap_s.is_none() && args.rate_hz.is_none() {
                s.look_ahead(|row| {
                    times.push(row.f64(t)?);
                    Ok(times.len() < PERIOD_RECORDS)
                })?;
            }
            from_euler(p.to_radians(), r.to_radians(), h.to_radians())
        } else {
            let a = [s.input_col("ax")?, s.input_col("ay")?, s.input_col("az")?];
            let m = [s.input_col("mx")?, s.input_col("my")?, s.input_col("mz")?];
            let mut window = InitWindow::default();
            let mut lines = (0, 0);
            let mut closed = false;
            s.look_ahead(|row| {
                let ti = row.f64(t)?;
                if times.first().is_some_and(|&t0| ti - t0 >= args.init_s) {
                    closed = true;
                    return Ok(false);
                }
                times.push(ti);
                lines = (if lines.0 == 0 { row.line() } else { lines.0 }, row.line());
                window.push(
                    ti,
                    [row.f64(a[0])?, row.f64(a[1])?, row.f64(a[2])?],
                    [row.f64(m[0])?, row.f64(m[1])?, row.f64(m[2])?],
                );
                Ok(true)
            })?;
            let place = format!("{}:{}-{}", s.place(), lines.0, lines.1);
            if !closed && s.deferred_error().is_none() {
                let span = times.last().zip(times.first()).map_or(0.0, |(b, a)| b - a);
                return Err(Error::data(
                    place,
                    format!(
                        "the recording ends {span} s after its start, within the --init-s window of {} s: there is no rest window to take the attitude from and nothing after it to integrate (a shorter --init-s, or --init)",
                        args.init_s
                    ),
                ));
            }
            match window.solve(RestLimits::default(), args.declination_deg.to_radians()) {
                Ok((p, r, h)) => from_euler(p, r, h),
                // A bad record that cut the window short explains the failure better.
                Err(e) => {
                    return Err(s
                        .take_deferred_error()
                        .unwrap_or_else(|| Error::data(place, e.to_string())));
                }
            }
        };
        let max_gap_s = match (args.max_gap_s, args.rate_hz) {
            (Some(g), _) => g,
            (None, Some(hz)) => 10.0 / hz,
            (None, None) => 10.0 * gyrocal::events::median_interval(&times).unwrap_or(0.1),
        };

        let qc = [
            s.output_col("q0"),
            s.output_col("q1"),
            s.output_col("q2"),
            s.output_col("q3"),
        ];
        let ec = [
            s.output_col("pitch"),
            s.output_col("roll"),
            s.output_col("heading"),
        ];
        let compass = args.compass.then(|| s.output_col("compass"));
        // The Euler angles follow from the quaternion alone, so either of the stream's two
        // threads can compute them (three arc functions a record, a sixth of the program's
        // work): whichever has time does.
        s.share_finish(move |out| {
            let [Some(w), Some(i), Some(j), Some(k)] = qc.map(|c| out.get(c)) else {
                return;
            };
            let (p, r, h) = euler_deg(Quaternion::new(w, i, j, k));
            for (c, v) in ec.iter().zip([p, r, h]) {
                out.set(*c, v);
            }
            if let Some(c) = compass {
                out.set(c, compass_deg(h));
            }
        });
        let fixed_dt = args.rate_hz.map(|hz| 1.0 / hz);
        let mut att = Integrator::new(method, q0);
        let mut last_t: Option<f64> = None;
        let summary = s.for_each(|row| -> Result<()> {
            let ti = row.f64(t)?;
            let w = [row.f64(g[0])? * to_rad, row.f64(g[1])? * to_rad, row.f64(g[2])? * to_rad];
            let q = match last_t {
                None => att.quaternion(),
                Some(prev) => {
                    let dt = ti - prev;
                    if dt < 0.0 || (dt == 0.0 && fixed_dt.is_none()) {
                        return Err(row.column_error(t, format!("time does not increase ({prev} then {ti}; see --rate-hz for a live capture)")));
                    }
                    if dt > max_gap_s {
                        return Err(row.column_error(t, format!("gap of {dt} s after t = {prev} (longest allowed {max_gap_s} s; see --max-gap-s)")));
                    }
                    att.step(w, fixed_dt.unwrap_or(dt))
                }
            };
            last_t = Some(ti);
            for (c, v) in qc.iter().zip([q.w, q.i, q.j, q.k]) {
                row.set(*c, v);
            }
            Ok(())
        })?;
        cli::report_skipped(&summary);
        Ok(())
    })
}
