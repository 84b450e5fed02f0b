//! gyro-kalman: the paper's per-axis Kalman filter for raw gyro rates.

use std::process::ExitCode;

use clap::Parser;
use gyrocal::events::Labeller;
use gyrocal::kalman::{DEFAULT_GATE_COUNT, DEFAULT_GATE_SIGMA, DEFAULT_Q, RateFilter, Settings};
use gyrocal::{Error, Result};
use gyrocal_cli::{self as cli, IoArgs, Triple};
use gyrocal_records::Stream;

/// Filter raw gyro rates with one scalar Kalman filter per axis (Cao & Zhang, section 2.1).
///
/// Model per axis: the rate is a random walk with process noise Q per sample, measured with
/// noise R; R is the square of the zero-bias stability (give `--r`, or `--bias-stability` and the
/// program squares it; gyro-allan measures it). The state starts at 0 with a diffuse prior,
/// P0 = infinity, so the first sample is the first estimate; `--p0` sets a finite prior instead.
/// With Q = 0 the output is the running mean since the last restart.
///
/// Restarts, so that a rate step is not smeared over the next plateau: whenever `seg` changes,
/// and whenever `--gate-count` consecutive samples each have, on some axis, an innovation beyond
/// `--gate` predicted standard deviations (sqrt(P + Q + R)); the filter restarts on all axes from
/// those samples. A single sample beyond the gate is treated as an outlier and left out.
///
/// The filtered rates replace `gx gy gz`; `--keep-raw` appends the raw values as `gx_raw gy_raw
/// gz_raw` (for a before/after plot like the paper's Fig. 2).
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    long_about,
    after_help = "Example:\n  gyro-capture --port /dev/ttyUSB0 | gyro-kalman --bias-stability 0.02 --keep-raw > filtered.csv"
)]
struct Cli {
    /// Measurement noise variance R in squared input units: one value or `Rx,Ry,Rz`.
    #[arg(long, value_name = "VARIANCE", conflicts_with = "bias_stability", value_parser = cli::positive_triple)]
    r: Option<Triple>,

    /// Zero-bias stability (standard deviation, input units): R is its square. One value or three.
    #[arg(long, value_name = "SIGMA", conflicts_with = "noise", value_parser = cli::positive_triple)]
    bias_stability: Option<Triple>,

    /// Take R from gyro-allan's `--params` file (its `kalman_r`).
    #[arg(long, value_name = "FILE", conflicts_with = "r")]
    noise: Option<std::path::PathBuf>,

    /// Process noise variance Q per sample, in squared input units: one value or `Qx,Qy,Qz`.
    #[arg(long, value_name = "VARIANCE", default_value_t = Triple([DEFAULT_Q; 3]), value_parser = cli::non_negative_triple)]
    q: Triple,

    /// Finite initial state variance (squared input units); default: diffuse (infinite).
    #[arg(long, value_name = "VARIANCE", value_parser = cli::positive)]
    p0: Option<f64>,

    /// Innovation gate, in predicted standard deviations (at most 1000).
    #[arg(long, value_name = "SIGMAS", default_value_t = DEFAULT_GATE_SIGMA, value_parser = cli::positive_up_to(1000.0))]
    gate: f64,

    /// Consecutive samples beyond the gate that restart the filter.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_GATE_COUNT, value_parser = cli::at_least_one)]
    gate_count: usize,

    /// Do not restart when `seg` changes (by default a `seg` column, if present, is used).
    #[arg(long)]
    ignore_seg: bool,

    /// Take the plateaus from a turntable event log instead of a `seg` column: the filter
    /// restarts where each plateau begins and ends (records must be in time order).
    #[arg(long, value_name = "FILE", conflicts_with = "ignore_seg")]
    events: Option<std::path::PathBuf>,

    /// Append the raw rates as `gx_raw gy_raw gz_raw`.
    #[arg(long)]
    keep_raw: bool,

    #[command(flatten)]
    io: IoArgs,
}

fn main() -> ExitCode {
    cli::run("gyro-kalman", || {
        let args: Cli = cli::parse()?;
        let r = match (args.r, args.bias_stability, &args.noise) {
            (Some(r), _, _) => r.0,
            (None, Some(s), _) => s.0.map(|x| x * x),
            (None, None, Some(path)) => cli::files::noise_report(path)?.kalman_r,
            (None, None, None) => {
                return Err(Error::usage_msg(
                    "give --r VARIANCE, --bias-stability SIGMA or --noise FILE (gyro-allan measures it on a static recording)",
                ));
            }
        };
        let settings = Settings {
            r,
            q: args.q.0,
            p0: args.p0,
            gate_sigma: args.gate,
            gate_count: args.gate_count,
        };

        let mut s = Stream::open(args.io.input.as_deref(), &(&args.io).into())?;
        let g = s.input_cols(["gx", "gy", "gz"])?;
        let seg = if args.ignore_seg || args.events.is_some() {
            None
        } else {
            s.maybe_col("seg")
        };
        let mut labeller = match &args.events {
            Some(p) => Some(Labeller::new(cli::files::windows(p)?)),
            None => None,
        };
        let t_col = if labeller.is_some() {
            Some(s.input_col("t")?)
        } else {
            None
        };
        let raw = args.keep_raw.then(|| {
            [
                s.output_col("gx_raw"),
                s.output_col("gy_raw"),
                s.output_col("gz_raw"),
            ]
        });
        let mut filter = RateFilter::new(settings);
        let summary = s.for_each(|row| -> Result<()> {
            let z = [row.f64(g[0])?, row.f64(g[1])?, row.f64(g[2])?];
            let seg = match (seg, &mut labeller, t_col) {
                (Some(c), _, _) => match row.opt_f64(c)? {
                    Some(v) if v >= 0.0 && v.fract() == 0.0 && v < 9.0e15 => Some(v as i64),
                    Some(v) => {
                        return Err(
                            row.column_error(c, format!("not a plateau id (an integer >= 0): {v}"))
                        );
                    }
                    None => None,
                },
                (None, Some(l), Some(tc)) => l
                    .label(row.f64(tc)?)
                    .map_err(|e| row.column_error(tc, e))?
                    .map(|w| i64::from(w.seg)),
                _ => None,
            };
            let x = filter.update(z, seg);
            for i in 0..3 {
                row.set(g[i], x[i]);
                if let Some(raw) = raw {
                    row.copy(raw[i], g[i]);
                }
            }
            Ok(())
        })?;
        cli::report_skipped(&summary);
        Ok(())
    })
}
