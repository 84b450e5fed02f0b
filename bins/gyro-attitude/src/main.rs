//! gyro-attitude: attitude from gyro rates by quaternion update (Cao & Zhang, section 3).

use std::process::ExitCode;

use clap::{Parser, ValueEnum};
use gyrocal::attitude::{
    InitWindow, Integrator, Method, RestLimits, compass_deg, euler_deg, from_euler,
};
use gyrocal::fusion::{self, Ahrs, Sensor};
use gyrocal::{Error, Result};
use gyrocal_cli::{self as cli, IoArgs, Triple};
use gyrocal_records::{Col, Repeat, Row, Stream};
use nalgebra::{Quaternion, Vector3};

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
/// `--sample-rate-hz` integrates with the instrument's fixed interval instead (`t` may then repeat
/// but not go back, and the gap check, by default 10 intervals, still reads it).
///
/// `--fusion` runs x-io's Fusion AHRS instead (the revised Madgwick filter with
/// acceleration and magnetic rejection, contract section 8.5): the gyro integrated with a
/// feedback towards gravity (`ax ay az`, g) and the field (`mx my mz`, any unit; left out when
/// the columns are absent or with `--no-mag`), so that pitch and roll hold for hours. Unless
/// `--init` or `--init-s` is given it starts as Fusion does, from the identity with its gain
/// falling from 10 to `--fusion-gain` over 3 s. Fusion counts its start-up and rejection timeout in
/// updates at the nominal sampling rate: `--nominal-rate-hz`, `--sample-rate-hz`, or the median
/// interval of the first records.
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
    after_help = "Examples:\n  gyro-capture --port /dev/ttyUSB0 | gyro-apply --cal cal.json | gyro-attitude --method coning --compass\n  gyro-apply --cal cal.json --cal mag.json run.csv | gyro-attitude --fusion --flags"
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
    /// initial attitude [default: 2; with --fusion, none: Fusion's start-up]
    #[arg(long, value_name = "SECONDS", value_parser = cli::positive_up_to(86400.0))]
    init_s: Option<f64>,

    /// Initial attitude given outright, `pitch,roll,heading` in degrees (eq. 8's angles).
    #[arg(long, value_name = "P,R,H", allow_hyphen_values = true)]
    init: Option<Triple>,

    /// Magnetic declination in degrees, east of true north positive.
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 0.0,
        allow_hyphen_values = true,
        value_parser = cli::within(-180.0, 180.0)
    )]
    declination_deg: f64,

    /// Longest allowed interval between records, in seconds.
    #[arg(long, value_name = "SECONDS", value_parser = cli::positive_up_to(86400.0))]
    max_gap_s: Option<f64>,

    /// Integrate with a fixed interval of 1/HZ seconds (the instrument's sampling rate)
    /// rather than the differences of `t`.
    #[arg(long, value_name = "HZ", alias = "rate-hz", value_parser = cli::positive_up_to(1e6))]
    sample_rate_hz: Option<f64>,

    /// Add a `compass` column: heading clockwise from north, in [0, 360).
    #[arg(long)]
    compass: bool,

    /// Run x-io's Fusion AHRS (gyro with accelerometer and magnetometer feedback) instead of
    /// integrating the gyro alone.
    #[arg(long, conflicts_with_all = ["method", "no_normalize"])]
    fusion: bool,

    /// Fusion: feedback gain (1/s), the corner of the complementary filter; 0 is gyro only,
    /// at most 10 (above, the accelerometer's noise is the attitude).
    #[arg(long, requires = "fusion", default_value_t = 0.5, value_parser = cli::within(0.0, 10.0))]
    fusion_gain: f64,

    /// Fusion: the gyro's range in deg/s; rates above 98 % of it restart the filter. 0 turns
    /// the check off.
    #[arg(long, value_name = "DPS", requires = "fusion", default_value_t = 2000.0, value_parser = cli::within(0.0, 1e5))]
    gyro_range_dps: f64,

    /// Fusion: the accelerometer is left out of an update whose inclination differs from the
    /// estimate's by more than this (degrees, up to 90; 0 turns rejection off).
    #[arg(long, value_name = "DEG", requires = "fusion", default_value_t = 10.0, value_parser = cli::within(0.0, 90.0))]
    accel_rejection_deg: f64,

    /// Fusion: likewise the magnetometer, on heading.
    #[arg(long, value_name = "DEG", requires = "fusion", default_value_t = 10.0, value_parser = cli::within(0.0, 90.0))]
    mag_rejection_deg: f64,

    /// Fusion: after this long rejected (most updates), a sensor is used again whatever its
    /// error. 0 turns both rejections off.
    #[arg(long, value_name = "SECONDS", requires = "fusion", default_value_t = 5.0, value_parser = cli::within(0.0, 3600.0))]
    rejection_timeout_s: f64,

    /// Fusion: integral gain (1/s^2) of a gyro bias estimate carried in the filter, learned
    /// in motion as at rest (Fusion has none: 0). The estimate converges with a time constant
    /// of about fusion-gain / bias-gain.
    #[arg(long, requires = "fusion", default_value_t = 0.0, value_parser = cli::within(0.0, 10.0))]
    bias_gain: f64,

    /// Fusion: the nominal sampling rate, which counts the start-up ramp and the rejection
    /// timeout in updates as Fusion's `sampleRate` setting does [default: --sample-rate-hz, or the
    /// median interval of the first records]
    #[arg(long, value_name = "HZ", requires = "fusion", value_parser = cli::positive_up_to(1e6))]
    nominal_rate_hz: Option<f64>,

    /// Fusion: leave the magnetometer out (heading then follows the gyro alone, from 0 or
    /// --init).
    #[arg(long, requires = "fusion")]
    no_mag: bool,

    /// Fusion: add `accel_rejected mag_rejected` columns, 1 where the update left the sensor
    /// out.
    #[arg(long, requires = "fusion")]
    flags: bool,

    #[command(flatten)]
    io: IoArgs,
}

/// The initial attitude's default window for the gyro-only methods, seconds.
const DEFAULT_INIT_S: f64 = 2.0;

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

/// The filter that turns each record into an attitude.
enum Propagator {
    Gyro(Integrator),
    Fusion {
        ahrs: Box<Ahrs>,
        accel: [Col; 3],
        mag: Option<[Col; 3]>,
        last_mag: Repeat<Vector3<f64>, 3>,
        /// Output columns of the rejection flags.
        flags: Option<[Col; 2]>,
        /// The filter runs in magnetic ENU; this turns its attitude into true ENU (None with
        /// no declination).
        to_true: Option<Quaternion<f64>>,
    },
}

/// A rotation about Up by `angle` radians (counter-clockwise seen from above).
fn about_up(angle: f64) -> Quaternion<f64> {
    Quaternion::new((angle / 2.0).cos(), 0.0, 0.0, (angle / 2.0).sin())
}

fn main() -> ExitCode {
    cli::run("gyro-attitude", || {
        let args: Cli = cli::parse()?;
        let mut s = Stream::open(args.io.input.as_deref(), &(&args.io).into())?;
        let t = s.input_col("t")?;
        let g = s.input_cols(["gx", "gy", "gz"])?;
        let fusion_cols = fusion_columns(&args, &s)?;
        // Look ahead: the rest window (for the initial attitude) or a few records (for the
        // sampling interval). Both are bounded, so memory stays constant.
        let mut times = Vec::new();
        let q0 = initial_attitude(&args, &mut s, t, &mut times)?;
        let mut timing = Timing::new(&args, &mut s, t, &mut times)?;
        let qc = [
            s.output_col("q0"),
            s.output_col("q1"),
            s.output_col("q2"),
            s.output_col("q3"),
        ];
        share_euler(&args, &mut s, qc);
        let mut prop = propagator(&args, &mut s, fusion_cols, q0, timing.median)?;
        let to_rad = match args.gyro_unit {
            GyroUnit::DegPerS => std::f64::consts::PI / 180.0,
            GyroUnit::RadPerS => 1.0,
        };
        let summary = s.for_each(|row| -> Result<()> {
            let ti = row.f64(t)?;
            let w = [
                row.f64(g[0])? * to_rad,
                row.f64(g[1])? * to_rad,
                row.f64(g[2])? * to_rad,
            ];
            let dt = timing.interval(row, t, ti)?;
            let q = prop.update(row, w, dt, g[0], t)?;
            for (c, v) in qc.iter().zip([q.w, q.i, q.j, q.k]) {
                row.set(*c, v);
            }
            Ok(())
        })?;
        cli::report_skipped(&summary);
        Ok(())
    })
}

/// The columns of Fusion's aiding sensors: the accelerometer's, and the magnetometer's if it
/// is used.
type FusionCols = ([Col; 3], Option<[Col; 3]>);

/// Fusion's aiding sensors: the accelerometer always, the magnetometer where its columns are
/// (all three: a partial set is an error naming what is missing); `None` without `--fusion`.
fn fusion_columns(args: &Cli, s: &Stream) -> Result<Option<FusionCols>> {
    if !args.fusion {
        return Ok(None);
    }
    let accel = s.input_cols(["ax", "ay", "az"])?;
    let names = ["mx", "my", "mz"];
    let mag = if args.no_mag || names.iter().all(|n| s.maybe_col(n).is_none()) {
        None
    } else {
        Some(s.input_cols(names)?)
    };
    if mag.is_none() && args.init_s.is_some() {
        return Err(Error::usage(
            "--init-s",
            "takes the initial heading from mx my mz, which this run does not use: leave it out (Fusion's start-up, heading 0) or give --init",
        ));
    }
    Ok(Some((accel, mag)))
}

/// The attitude to start from: `--init`, or the rest window of the first `--init-s` seconds
/// (read ahead, its times kept in TIMES), or none (Fusion's own start-up).
fn initial_attitude(
    args: &Cli,
    s: &mut Stream,
    t: Col,
    times: &mut Vec<f64>,
) -> Result<Option<Quaternion<f64>>> {
    if let Some(Triple([p, r, h])) = args.init {
        return Ok(Some(from_euler(
            p.to_radians(),
            r.to_radians(),
            h.to_radians(),
        )));
    }
    let init_s = match (args.init_s, args.fusion) {
        (Some(w), _) => w,
        (None, false) => DEFAULT_INIT_S,
        (None, true) => return Ok(None),
    };
    let a = s.input_cols(["ax", "ay", "az"])?;
    let m = s.input_cols(["mx", "my", "mz"])?;
    let mut window = InitWindow::default();
    let mut lines = (0, 0);
    let mut closed = false;
    s.look_ahead(|row| {
        let ti = row.f64(t)?;
        if times.first().is_some_and(|&t0| ti - t0 >= init_s) {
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
                "the recording ends {span} s after its start, within the --init-s window of {init_s} s: there is no rest window to take the attitude from and nothing after it to integrate (a shorter --init-s, or --init)"
            ),
        ));
    }
    match window.solve(RestLimits::default(), args.declination_deg.to_radians()) {
        Ok((p, r, h)) => Ok(Some(from_euler(p, r, h))),
        // A bad record that cut the window short explains the failure better.
        Err(e) => Err(s
            .take_deferred_error()
            .unwrap_or_else(|| Error::data(place, e.to_string()))),
    }
}

/// The time step of each record: the interval of `t`, or the instrument's fixed interval
/// (`--sample-rate-hz`), each checked against the longest gap allowed.
struct Timing {
    /// The median interval of the records read ahead, when any were.
    median: Option<f64>,
    max_gap_s: f64,
    fixed_dt: Option<f64>,
    last_t: Option<f64>,
}

impl Timing {
    /// The timing of the run: the sampling interval is needed for the default --max-gap-s and
    /// for Fusion's nominal rate; with both given (or a window read into TIMES), nothing more
    /// is held back and a live stream's first record goes out at once.
    fn new(args: &Cli, s: &mut Stream, t: Col, times: &mut Vec<f64>) -> Result<Timing> {
        let need_period = args.max_gap_s.is_none()
            || (args.fusion && args.sample_rate_hz.is_none() && args.nominal_rate_hz.is_none());
        if times.is_empty() && need_period && args.sample_rate_hz.is_none() {
            s.look_ahead(|row| {
                times.push(row.f64(t)?);
                Ok(times.len() < PERIOD_RECORDS)
            })?;
        }
        let median = gyrocal::events::median_interval(times);
        let max_gap_s = match (args.max_gap_s, args.sample_rate_hz) {
            (Some(g), _) => g,
            (None, Some(hz)) => 10.0 / hz,
            (None, None) => 10.0 * median.unwrap_or(0.1),
        };
        Ok(Timing {
            median,
            max_gap_s,
            fixed_dt: args.sample_rate_hz.map(|hz| 1.0 / hz),
            last_t: None,
        })
    }

    /// The step to the record at TI. The first record has none: it is the start (gyro only)
    /// or an update of zero length (Fusion, whose start-up ramp counts it as Fusion's example
    /// does).
    fn interval(&mut self, row: &Row<'_>, t: Col, ti: f64) -> Result<Option<f64>> {
        let dt = match self.last_t {
            None => None,
            Some(prev) => {
                let dt = ti - prev;
                if dt < 0.0 || (dt == 0.0 && self.fixed_dt.is_none()) {
                    return Err(row.column_error(t, format!("time does not increase ({prev} then {ti}; see --sample-rate-hz for a live capture)")));
                }
                if dt > self.max_gap_s {
                    return Err(row.column_error(t, format!("gap of {dt} s after t = {prev} (longest allowed {} s; see --max-gap-s)", self.max_gap_s)));
                }
                Some(self.fixed_dt.unwrap_or(dt))
            }
        };
        self.last_t = Some(ti);
        Ok(dt)
    }
}

/// The filter the options ask for, starting from Q0 (or its own start).
fn propagator(
    args: &Cli,
    s: &mut Stream,
    fusion_cols: Option<FusionCols>,
    q0: Option<Quaternion<f64>>,
    median: Option<f64>,
) -> Result<Propagator> {
    let Some((accel, mag)) = fusion_cols else {
        let method = match args.method {
            MethodArg::FirstOrder => Method::FirstOrder {
                normalize: !args.no_normalize,
            },
            MethodArg::Exact => Method::Exact,
            MethodArg::Coning => Method::Coning,
        };
        let q0 = q0.unwrap_or_else(Quaternion::identity);
        return Ok(Propagator::Gyro(Integrator::new(method, q0)));
    };
    let settings = fusion::Settings {
        gain: args.fusion_gain,
        gyro_range_dps: args.gyro_range_dps,
        accel_rejection_deg: args.accel_rejection_deg,
        mag_rejection_deg: args.mag_rejection_deg,
        rejection_timeout_s: args.rejection_timeout_s,
        // One record alone has no interval: any rate serves, nothing integrates.
        sample_rate_hz: args
            .nominal_rate_hz
            .or(args.sample_rate_hz)
            .or(median.filter(|&m| m > 0.0).map(|m| 1.0 / m))
            .unwrap_or(100.0),
        bias_gain: args.bias_gain,
        ..fusion::Settings::default()
    };
    if let Some(problem) = settings.problem() {
        return Err(Error::usage_msg(format!("--fusion: {problem}")));
    }
    let mut ahrs = Box::new(Ahrs::new(settings));
    let decl = args.declination_deg.to_radians();
    if let Some(q) = q0 {
        ahrs.start_from(about_up(decl) * q);
    }
    let flags = args
        .flags
        .then(|| [s.output_col("accel_rejected"), s.output_col("mag_rejected")]);
    Ok(Propagator::Fusion {
        ahrs,
        accel,
        mag,
        // A magnetometer read more slowly than the gyro repeats its fields.
        last_mag: Repeat::default(),
        flags,
        // No declination, no turn (a product with the identity costs as much).
        to_true: (decl != 0.0).then(|| about_up(-decl)),
    })
}

/// The Euler angles (and the compass heading) follow from the quaternion alone, so either of
/// the stream's two threads can compute them (three arc functions a record, a sixth of the
/// program's work): whichever has time does.
fn share_euler(args: &Cli, s: &mut Stream, qc: [Col; 4]) {
    let ec = [
        s.output_col("pitch"),
        s.output_col("roll"),
        s.output_col("heading"),
    ];
    let compass = args.compass.then(|| s.output_col("compass"));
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
}

impl Propagator {
    /// The attitude after the record ROW's rates W (rad/s) over DT; an input Fusion refuses
    /// is an error at its column (GX for the gyro, T for the interval).
    fn update(
        &mut self,
        row: &mut Row<'_>,
        w: [f64; 3],
        dt: Option<f64>,
        gx: Col,
        t: Col,
    ) -> Result<Quaternion<f64>> {
        match self {
            Propagator::Gyro(att) => Ok(match dt {
                None => att.quaternion(),
                Some(dt) => att.step(w, dt),
            }),
            Propagator::Fusion {
                ahrs,
                accel,
                mag,
                last_mag,
                flags,
                to_true,
            } => {
                let read = |c: &[Col; 3]| -> Result<Vector3<f64>> {
                    Ok(Vector3::new(row.f64(c[0])?, row.f64(c[1])?, row.f64(c[2])?))
                };
                let a = read(accel)?;
                let m = match mag {
                    Some(c) => Some(row.f64s_or_repeat(*c, last_mag, Vector3::from)?),
                    None => None,
                };
                let gyro_dps = Vector3::from(w).map(f64::to_degrees);
                let q = ahrs
                    .update(gyro_dps, a, m, dt.unwrap_or(0.0))
                    .map_err(|e| {
                        let col = match e.sensor {
                            Sensor::Gyro => gx,
                            Sensor::Accel => accel[0],
                            Sensor::Mag => mag.map_or(accel[0], |m| m[0]),
                            Sensor::Interval => t,
                        };
                        row.column_error(col, e.to_string())
                    })?;
                if let Some([ca, cm]) = flags {
                    let f = ahrs.flags();
                    row.set(*ca, f64::from(u8::from(f.accel_ignored)));
                    row.set(*cm, f64::from(u8::from(f.mag_ignored)));
                }
                Ok(to_true.map_or(q, |r| r * q))
            }
        }
    }
}
