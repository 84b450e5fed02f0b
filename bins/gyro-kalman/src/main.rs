//! gyro-kalman: the paper's per-axis Kalman filter for raw gyro rates.

use std::process::ExitCode;

use clap::Parser;
use gyrocal::cli::{self, IoArgs};
use gyrocal::io::Stream;
use gyrocal::kalman::{DEFAULT_GATE_COUNT, DEFAULT_GATE_SIGMA, DEFAULT_Q, RateFilter, Settings};
use gyrocal::{Error, Result};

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
    #[arg(long, value_name = "VARIANCE", value_parser = per_axis, conflicts_with = "bias_stability")]
    r: Option<[f64; 3]>,

    /// Zero-bias stability (standard deviation, input units): R is its square. One value or three.
    #[arg(long, value_name = "SIGMA", value_parser = per_axis)]
    bias_stability: Option<[f64; 3]>,

    /// Process noise variance Q per sample, in squared input units: one value or `Qx,Qy,Qz`.
    #[arg(long, value_name = "VARIANCE", default_value_t = Triple([DEFAULT_Q; 3]))]
    q: Triple,

    /// Finite initial state variance (squared input units); default: diffuse (infinite).
    #[arg(long, value_name = "VARIANCE")]
    p0: Option<f64>,

    /// Innovation gate, in predicted standard deviations.
    #[arg(long, value_name = "SIGMAS", default_value_t = DEFAULT_GATE_SIGMA)]
    gate: f64,

    /// Consecutive samples beyond the gate that restart the filter.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_GATE_COUNT)]
    gate_count: usize,

    /// Do not restart when `seg` changes (by default a `seg` column, if present, is used).
    #[arg(long)]
    ignore_seg: bool,

    /// Append the raw rates as `gx_raw gy_raw gz_raw`.
    #[arg(long)]
    keep_raw: bool,

    #[command(flatten)]
    io: IoArgs,
}

/// Three values, given as one (for all axes) or three comma-separated.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Triple([f64; 3]);

impl std::fmt::Display for Triple {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [a, b, c] = self.0;
        if a == b && b == c {
            write!(f, "{a:e}")
        } else {
            write!(f, "{a:e},{b:e},{c:e}")
        }
    }
}

fn per_axis_values(s: &str) -> std::result::Result<[f64; 3], String> {
    let vals: Vec<f64> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .map_err(|_| format!("not a number: {p:?}"))
        })
        .collect::<std::result::Result<_, _>>()?;
    let v = match vals.as_slice() {
        [v] => [*v; 3],
        [a, b, c] => [*a, *b, *c],
        _ => return Err(format!("expected one value or three, got {}", vals.len())),
    };
    if v.iter().any(|x| !x.is_finite() || *x < 0.0) {
        return Err("values must be finite and not negative".into());
    }
    Ok(v)
}

fn per_axis(s: &str) -> std::result::Result<[f64; 3], String> {
    per_axis_values(s)
}

impl std::str::FromStr for Triple {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        per_axis_values(s).map(Triple)
    }
}

impl clap::builder::ValueParserFactory for Triple {
    type Parser = clap::builder::ValueParser;
    fn value_parser() -> Self::Parser {
        clap::builder::ValueParser::new(|s: &str| s.parse::<Triple>())
    }
}

fn main() -> ExitCode {
    cli::run("gyro-kalman", || {
        let args = Cli::parse();
        let r = match (args.r, args.bias_stability) {
            (Some(r), _) => r,
            (None, Some(s)) => s.map(|x| x * x),
            (None, None) => {
                return Err(Error::usage_msg(
                    "give --r VARIANCE or --bias-stability SIGMA (gyro-allan measures it on a static recording)",
                ));
            }
        };
        if r.iter().any(|&x| x <= 0.0) {
            return Err(Error::usage(
                "--r",
                "the measurement variance must be positive",
            ));
        }
        if args.gate.is_nan() || args.gate <= 0.0 || args.gate_count == 0 {
            return Err(Error::usage(
                "--gate",
                "the gate and its count must be positive",
            ));
        }
        let settings = Settings {
            r,
            q: args.q.0,
            p0: args.p0,
            gate_sigma: args.gate,
            gate_count: args.gate_count,
        };

        let mut s = Stream::open(args.io.input.as_deref(), &(&args.io).into())?;
        let g = [s.input_col("gx")?, s.input_col("gy")?, s.input_col("gz")?];
        let seg = if args.ignore_seg {
            None
        } else {
            s.maybe_col("seg")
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
            let seg = match seg {
                Some(c) => match row.opt_f64(c)? {
                    Some(v) if v >= 0.0 && v.fract() == 0.0 && v < 9.0e15 => Some(v as i64),
                    Some(v) => {
                        return Err(
                            row.column_error(c, format!("not a plateau id (an integer >= 0): {v}"))
                        );
                    }
                    None => None,
                },
                None => None,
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
