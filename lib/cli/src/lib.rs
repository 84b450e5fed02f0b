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
//! files a program writes besides stdout (never over an input, whole or not at all), and
//! [`files`], which reads the toolkit's own files named on the command line.

#![warn(missing_docs)]

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

use gyrocal_core::Result;
use gyrocal_records::{Format, StreamOptions};

pub mod files;
pub mod output;
pub use output::Outputs;

static PROGRAM: OnceLock<&'static str> = OnceLock::new();

/// Runs a program's body and maps its outcome to an exit code.
pub fn run(program: &'static str, body: impl FnOnce() -> Result<()>) -> ExitCode {
    let _ = PROGRAM.set(program);
    match output::check_stdout_open().and_then(|()| body()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if !e.is_broken_pipe() {
                eprintln!("{program}: {e}");
            }
            ExitCode::from(exit_code(&e))
        }
    }
}

/// The exit code an error means (contract section 7): 0 when the reader of the output went
/// away (`head`, a closed pipe), 1 for bad data or a device that misbehaved, 2 for bad usage
/// (a flag, or a file named on the command line).
pub fn exit_code(e: &gyrocal_core::Error) -> u8 {
    if e.is_broken_pipe() {
        return 0;
    }
    match e.kind() {
        gyrocal_core::error::Kind::Data => 1,
        gyrocal_core::error::Kind::Usage => 2,
    }
}

/// Parses the command line. `--help` and `--version` print and exit 0, as clap does; a bad
/// flag is a usage error whose message, like every other, starts with the program's name
/// (contract section 7) instead of clap's `error:`.
///
/// With `GYROCAL_GENERATE` set in the environment the program prints, instead of running, its
/// manual page (`man`) or its completion script (`bash`, `zsh`, `fish`, `elvish`,
/// `powershell`), made from the same definition that parses its flags, so that neither can
/// drift from the program (`make install` writes them).
pub fn parse<T: clap::Parser>() -> Result<T> {
    parse_from(std::env::args_os().collect())
}

/// [`parse`] of the given arguments (the program's name first): for a program that rewrites
/// its command line before clap sees it (a retired flag that became a subcommand).
pub fn parse_from<T: clap::Parser>(args: Vec<std::ffi::OsString>) -> Result<T> {
    parse_command(T::command(), args)
}

/// [`parse`] for a program installed under a second name (`gyro-bag` is `gyro-import`): its
/// help, manual page, completions and messages carry that name.
pub fn parse_named<T: clap::Parser>(name: &'static str) -> Result<T> {
    parse_command(
        T::command().name(name).bin_name(name),
        std::env::args_os().collect(),
    )
}

fn parse_command<T: clap::Parser>(cmd: clap::Command, args: Vec<std::ffi::OsString>) -> Result<T> {
    if let Some(what) = std::env::var_os("GYROCAL_GENERATE") {
        generate(cmd, &what.to_string_lossy())?;
        std::process::exit(0);
    }
    let parsed = cmd
        .clone()
        .try_get_matches_from(&args)
        .and_then(|m| T::from_arg_matches(&m))
        .map_err(|e| {
            if !e.use_stderr() {
                // Help and version: clap prints them on stdout and exits 0.
                e.exit();
            }
            let text = e.render().to_string();
            let text = text.strip_prefix("error: ").unwrap_or(&text).trim_end();
            gyrocal_core::Error::usage_msg(text.to_string())
        })?;
    for (old, new) in retired_names_used(&cmd, &args) {
        note(format_args!(
            "--{old} is now --{new}; the old name still works in this version and goes in the next"
        ));
    }
    Ok(parsed)
}

/// The retired flag names that `args` uses, each with the name that replaces it.
///
/// A renamed flag keeps its old name as a hidden alias for one version (contract section 6):
/// every hidden alias of a long option is such a name, so the list comes from the definition
/// itself. Only the subcommands that `args` chooses are searched, since one old name may have
/// meant different things in two of them; nothing after `--` is a flag.
pub fn retired_names_used(
    cmd: &clap::Command,
    args: &[std::ffi::OsString],
) -> Vec<(String, String)> {
    let mut used = Vec::new();
    let mut cmd = cmd.clone();
    cmd.build();
    let mut current = &cmd;
    for arg in args.iter().skip(1) {
        let Some(arg) = arg.to_str() else { continue };
        if arg == "--" {
            break;
        }
        if let Some(sub) = current.find_subcommand(arg) {
            current = sub;
            continue;
        }
        let Some(name) = arg.strip_prefix("--") else {
            continue;
        };
        let name = name.split_once('=').map_or(name, |(n, _)| n);
        for opt in current.get_arguments() {
            let visible = opt.get_visible_aliases().unwrap_or_default();
            let hidden = opt.get_all_aliases().unwrap_or_default();
            if hidden.contains(&name)
                && !visible.contains(&name)
                && let Some(long) = opt.get_long()
            {
                used.push((name.to_string(), long.to_string()));
            }
        }
    }
    used
}

/// Writes the manual page or a completion script of `cmd` on stdout (see [`parse`]).
fn generate(mut cmd: clap::Command, what: &str) -> Result<()> {
    use std::io::Write;
    let name = cmd.get_name().to_string();
    let mut out = Vec::new();
    if what == "man" {
        clap_mangen::Man::new(cmd)
            .render(&mut out)
            .map_err(|e| gyrocal_core::Error::io("<stdout>", e))?;
    } else {
        let shell: clap_complete::Shell = what.parse().map_err(|_| {
            gyrocal_core::Error::usage(
                "GYROCAL_GENERATE",
                format!("{what:?} is not man, bash, zsh, fish, elvish or powershell"),
            )
        })?;
        clap_complete::generate(shell, &mut cmd, name, &mut out);
    }
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(&out)
        .and_then(|()| stdout.flush())
        .map_err(|e| gyrocal_core::Error::io("<stdout>", e))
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

/// Files smaller than this are read too fast for a bar to tell anything.
pub const PROGRESS_MIN_BYTES: u64 = 1 << 20;

/// A progress bar that is cleared from the terminal when it is dropped.
#[derive(Debug)]
pub struct Progress(indicatif::ProgressBar);

impl Progress {
    /// A bar of `len` units on stderr, or `None` when stderr is not a terminal. `unit` is
    /// `bytes` (shown as sizes with a rate) or a word for what is counted (`s`, `records`).
    pub fn new(len: u64, unit: &str) -> Option<Self> {
        let program = PROGRAM.get().copied().unwrap_or("gyrocal");
        let template = if unit == "bytes" {
            format!(
                "{program} {{bar:40}} {{bytes}}/{{total_bytes}} {{bytes_per_sec}}, {{eta}} left"
            )
        } else {
            format!("{program} {{bar:40}} {{pos}}/{{len}} {unit} {{per_sec}}, {{eta}} left")
        };
        let bar = progress_bar(len, &template)?;
        bar.tick();
        Some(Progress(bar))
    }

    /// Moves the bar to `pos` units.
    pub fn set(&self, pos: u64) {
        self.0.set_position(pos);
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}

/// [`gyrocal_records::StreamOptions::progress`] for a program that writes its results at the
/// end (a fit, a figure): a bar by bytes for a file of [`PROGRESS_MIN_BYTES`] or more, when
/// stderr is a terminal.
pub fn file_progress(len: u64) -> Option<Box<dyn FnMut(u64)>> {
    if len < PROGRESS_MIN_BYTES {
        return None;
    }
    let bar = Progress::new(len, "bytes")?;
    Some(Box::new(move |n| bar.set(n)))
}

/// [`file_progress`] for a program that streams records to stdout: no bar when stdout is a
/// terminal too, where the bar would be drawn over the records.
pub fn stream_progress(len: u64) -> Option<Box<dyn FnMut(u64)>> {
    if std::io::stdout().is_terminal() {
        return None;
    }
    file_progress(len)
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
            progress: Some(stream_progress),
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
            progress: Some(file_progress),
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

#[cfg(test)]
mod tests {
    use super::*;
    use gyrocal_core::Error;

    #[test]
    fn exit_codes_follow_the_contract() {
        assert_eq!(exit_code(&Error::data("<stdin>:3", "bad")), 1);
        assert_eq!(exit_code(&Error::usage("--cal", "bad")), 2);
        let pipe = Error::io(
            "<stdout>",
            std::io::Error::from(std::io::ErrorKind::BrokenPipe),
        );
        assert_eq!(exit_code(&pipe), 0);
        let full = Error::io("<stdout>", std::io::Error::other("disk full"));
        assert_eq!(exit_code(&full), 1);
        // A file named on the command line that cannot be read is the user's to fix.
        let missing = Error::io("cal.json", std::io::Error::other("gone")).into_usage();
        assert_eq!(exit_code(&missing), 2);
    }
}
