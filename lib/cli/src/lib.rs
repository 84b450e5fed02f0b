//! gyrocal-cli: the one exit path and the flags every program shares.
//!
//! A program's `main` is `cli::run("gyro-apply", || { ... })`: the closure does the work and
//! returns [`Result`]; `run` prints `program: where: what` on stderr and turns the error into the
//! exit code of contract section 7 (broken pipe 0, data 1, usage 2). Nothing else in the library
//! prints; [`note`] is for the few lines a program owes its user on stderr (skipped rows, summaries).
//!
//! Beside the exit path: [`parse`] (clap, its errors under the program's name), [`IoArgs`]
//! (the input and output flags of a record stream, turned into `StreamOptions` with SIGINT and
//! SIGTERM armed by [`stop_on_signals`]), the value parsers that state a flag's range once
//! ([`positive`], [`non_negative`], [`at_least_one`], [`format_parser`], ...), [`Triple`] for
//! per-axis values, [`progress_bar`] (on stderr, only on a terminal), and [`Outputs`], the
//! files a program writes besides stdout (never over an input, whole or not at all).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

use gyrocal_core::Result;
use gyrocal_records::{Format, StreamOptions};

pub mod output;
pub use output::Outputs;

static PROGRAM: OnceLock<&'static str> = OnceLock::new();

/// Runs a program's body and maps its outcome to an exit code.
pub fn run(program: &'static str, body: impl FnOnce() -> Result<()>) -> ExitCode {
    let _ = PROGRAM.set(program);
    match output::check_stdout_open().and_then(|()| body()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.is_broken_pipe() => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{program}: {e}");
            // exit_code() is 1 or 2 here; both fit in u8.
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

/// Parses the command line. `--help` and `--version` print and exit 0, as clap does; a bad
/// flag is a usage error whose message, like every other, starts with the program's name
/// (contract section 7) instead of clap's `error:`.
pub fn parse<T: clap::Parser>() -> Result<T> {
    T::try_parse().map_err(|e| {
        if !e.use_stderr() {
            // Help and version: clap prints them on stdout and exits 0.
            e.exit();
        }
        let text = e.render().to_string();
        let text = text.strip_prefix("error: ").unwrap_or(&text).trim_end();
        gyrocal_core::Error::usage_msg(text.to_string())
    })
}

/// Prints one line on stderr, prefixed with the program's name.
pub fn note(msg: impl std::fmt::Display) {
    let program = PROGRAM.get().copied().unwrap_or("gyrocal");
    eprintln!("{program}: {msg}");
}

/// True when stderr is a terminal, so progress bars are worth drawing.
pub fn stderr_is_terminal() -> bool {
    std::io::stderr().is_terminal()
}

/// A progress bar on stderr with an indicatif `template`, or `None` when stderr is not a
/// terminal (a pipe or a log file gets no bar).
pub fn progress_bar(len: u64, template: &str) -> Option<indicatif::ProgressBar> {
    if !stderr_is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    Some(bar)
}

/// Input and output flags shared by every program that streams records.
#[derive(Debug, Clone, clap::Args)]
pub struct IoArgs {
    /// Input file; `-` or nothing reads stdin. CSV or NDJSON, told apart by the first byte.
    #[arg(value_name = "INPUT")]
    pub input: Option<PathBuf>,

    /// Output format; by default the format that was read.
    #[arg(long, value_name = "FORMAT", value_parser = format_parser())]
    pub output: Option<Format>,

    /// Skip rows with a missing or malformed value instead of stopping; the count and the first
    /// such row are reported on stderr at the end.
    #[arg(long)]
    pub skip_bad: bool,
}

impl From<&IoArgs> for StreamOptions {
    fn from(a: &IoArgs) -> Self {
        StreamOptions {
            output: a.output,
            skip_bad: a.skip_bad,
            stop: Some(stop_on_signals),
        }
    }
}

/// Input flags of a program whose output is not a record stream (a calibration file, a
/// figure): [`IoArgs`] without `--output`, which such a program would ignore.
#[derive(Debug, Clone, clap::Args)]
pub struct ReadArgs {
    /// Input file; `-` or nothing reads stdin. CSV or NDJSON, told apart by the first byte.
    #[arg(value_name = "INPUT")]
    pub input: Option<PathBuf>,

    /// Skip rows with a missing or malformed value instead of stopping; the count and the first
    /// such row are reported on stderr at the end.
    #[arg(long)]
    pub skip_bad: bool,
}

impl From<&ReadArgs> for StreamOptions {
    fn from(a: &ReadArgs) -> Self {
        StreamOptions {
            output: None,
            skip_bad: a.skip_bad,
            stop: Some(stop_on_signals),
        }
    }
}

/// A record format flag: `csv` or `ndjson` (clap lists them in `--help`).
pub fn format_parser() -> impl clap::builder::TypedValueParser<Value = Format> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(["csv", "ndjson"]).map(|s| match s.as_str() {
        "ndjson" => Format::Ndjson,
        _ => Format::Csv,
    })
}

/// Set by SIGINT or SIGTERM once a stream runs (see [`stop_on_signals`]).
static STOP: std::sync::LazyLock<Arc<AtomicBool>> =
    std::sync::LazyLock::new(|| Arc::new(AtomicBool::new(false)));

/// Arms SIGINT and SIGTERM for a record stream (the `stop` of [`StreamOptions`], called when
/// the stream's `for_each` starts): a signal ends the stream at the next record boundary, as
/// the end of the input would, and the program exits 0. A second signal ends the process at
/// once (exit 130), for a stage left waiting on an input that sends nothing more.
pub fn stop_on_signals() -> Arc<AtomicBool> {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // If this fails the default action stays (the process ends at the signal): worse,
            // but no reason to refuse to run.
            let _ = signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&STOP))
                .and_then(|_| signal_hook::flag::register(sig, Arc::clone(&STOP)));
        }
    });
    Arc::clone(&STOP)
}

/// Reports skipped rows and a stop by a signal, if any, the way every program does it.
pub fn report_skipped(summary: &gyrocal_records::Summary) {
    if summary.interrupted {
        note(format!(
            "stopped by a signal after {} record(s), all of them written",
            summary.records
        ));
    }
    if summary.skipped > 0 {
        let first = summary.first_skipped.as_deref().unwrap_or("");
        note(format!(
            "skipped {} bad row(s) of {} (first: {first})",
            summary.skipped,
            summary.skipped + summary.records
        ));
    }
}

/// Value parsers for numeric flags, so that a range check is stated once, beside the flag:
/// `#[arg(long, value_parser = cli::positive)]`.
pub fn positive(s: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("must be a positive number, not {s:?}")),
    }
}

/// A number in `[lo, hi]`: the range that makes sense for the flag, stated beside it
/// (`value_parser = cli::within(0.0, 10.0)`), so that a value far outside it is a usage
/// error rather than a run that ends in nonsense or blames the data.
pub fn within(
    lo: f64,
    hi: f64,
) -> impl Fn(&str) -> std::result::Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| match s.trim().parse::<f64>() {
        Ok(v) if (lo..=hi).contains(&v) => Ok(v),
        _ => Err(format!("must be a number from {lo} to {hi}, not {s:?}")),
    }
}

/// A number in `(0, hi]`: positive, and at most what makes sense for the flag.
pub fn positive_up_to(
    hi: f64,
) -> impl Fn(&str) -> std::result::Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| match s.trim().parse::<f64>() {
        Ok(v) if v > 0.0 && v <= hi => Ok(v),
        _ => Err(format!("must be a positive number up to {hi}, not {s:?}")),
    }
}

/// A finite number >= 0.
pub fn non_negative(s: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("must be a number >= 0, not {s:?}")),
    }
}

/// Any finite number.
pub fn finite(s: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("must be a finite number, not {s:?}")),
    }
}

/// A finite number other than zero.
pub fn non_zero(s: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v != 0.0 => Ok(v),
        _ => Err(format!("must be a non-zero number, not {s:?}")),
    }
}

/// A count of at least one.
pub fn at_least_one(s: &str) -> std::result::Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("must be a whole number >= 1, not {s:?}")),
    }
}

/// Three positive numbers (or one for all three).
pub fn positive_triple(s: &str) -> std::result::Result<Triple, String> {
    let t: Triple = s.parse()?;
    if t.0.iter().all(|v| *v > 0.0) {
        Ok(t)
    } else {
        Err(format!("must be positive, not {s:?}"))
    }
}

/// Three numbers >= 0 (or one for all three).
pub fn non_negative_triple(s: &str) -> std::result::Result<Triple, String> {
    let t: Triple = s.parse()?;
    if t.0.iter().all(|v| *v >= 0.0) {
        Ok(t)
    } else {
        Err(format!("must be >= 0, not {s:?}"))
    }
}

/// Three non-zero numbers (or one for all three).
pub fn non_zero_triple(s: &str) -> std::result::Result<Triple, String> {
    let t: Triple = s.parse()?;
    if t.0.iter().all(|v| *v != 0.0) {
        Ok(t)
    } else {
        Err(format!("must not be zero, not {s:?}"))
    }
}

/// A flag value for the three axes: one number (for all) or three, comma-separated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triple(pub [f64; 3]);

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

impl std::str::FromStr for Triple {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let vals: Vec<f64> = s
            .split(',')
            .map(|p| match p.trim().parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(format!("not a finite number: {p:?}")),
            })
            .collect::<std::result::Result<_, _>>()?;
        match vals.as_slice() {
            [v] => Ok(Triple([*v; 3])),
            [a, b, c] => Ok(Triple([*a, *b, *c])),
            _ => Err(format!("expected one value or three, got {}", vals.len())),
        }
    }
}

impl clap::builder::ValueParserFactory for Triple {
    type Parser = clap::builder::ValueParser;
    fn value_parser() -> Self::Parser {
        clap::builder::ValueParser::new(|s: &str| s.parse::<Triple>())
    }
}
