//! turntable-step: drives a rate table through a plan and logs the plateaus.

mod table;

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use clap::{Parser, ValueEnum};
use gyrocal::events::{Event, Kind};
use gyrocal::plan::{Plan, Plateau};
use gyrocal::{Error, Result};
use gyrocal_cli as cli;
use table::{Ascii, Manual, State, Table};

/// Drive a rate table through a plan; the event log (contract section 3) on stdout.
///
/// The plan (contract section 5) is checked before anything moves: a rate above
/// `max_rate_dps` refuses the whole plan (exit 2). Then, per plateau: the position move a step
/// asks for, `RATE`, `STATUS` polled until `STABLE` (within the plan's `stable_timeout_s`),
/// `settle_s` of waiting, `settled`, `dwell_s` of holding (STATUS still watched), `dwell_end`.
///
/// Safety: whatever ends the run (the end of the plan, an error, a table that stops answering
/// after `--retries`, a FAULT, a rate off by more than `--rate-tol-dps`, SIGINT, SIGTERM) the
/// table is sent STOP (within 100 ms of a signal) and the log ends with `abort` (when the plan
/// did not finish, with the reason) and `stop`. Backends: `ascii` (the reference protocol on
/// `--port`) and `manual` (tells an operator on the terminal what to set and waits for Enter).
/// `--dry-run` prints the planned timeline without a port, at once.
#[derive(Debug, Parser)]
#[command(
    version,
    about,
    long_about,
    after_help = "Example:\n  turntable-step --port /dev/ttyS0 --plan testdata/sim/table1-plan.toml > run/events.ndjson"
)]
struct Cli {
    /// The table's serial port (ascii backend).
    #[arg(long, value_name = "DEV", required_unless_present_any = ["dry_run", "backend"])]
    port: Option<PathBuf>,
    /// The serial line's speed in baud.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// The plan (TOML).
    #[arg(long, value_name = "FILE")]
    plan: PathBuf,
    /// How the table is driven: `ascii`, the reference protocol on --port; `manual`, an
    /// operator at the table's front panel, prompted on the terminal.
    #[arg(long, value_enum, default_value_t = Backend::Ascii)]
    backend: Backend,
    /// Print the timeline the plan would take, without a table.
    #[arg(long)]
    dry_run: bool,
    /// Seconds to wait for each answer.
    #[arg(long, default_value_t = 1.0, value_parser = cli::positive)]
    reply_timeout_s: f64,
    /// Tries of a command that got no answer before the table counts as gone.
    #[arg(long, default_value_t = 3)]
    retries: u32,
    /// During settle and dwell, abort if the table's rate is off by more than this.
    #[arg(long, default_value_t = 0.5, value_parser = cli::positive)]
    rate_tol_dps: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Backend {
    Ascii,
    Manual,
}

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The event log on stdout, one flushed line per event.
struct Log {
    out: std::io::Stdout,
}

impl Log {
    fn emit(&mut self, e: &Event) -> Result<()> {
        let mut o = self.out.lock();
        writeln!(o, "{}", e.to_line())
            .and_then(|()| o.flush())
            .map_err(|e| Error::io("<stdout>", e))
    }
}

fn main() -> ExitCode {
    cli::run("turntable-step", || {
        let args: Cli = cli::parse()?;
        let plan = cli::files::plan(&args.plan)?;
        let mut log = Log {
            out: std::io::stdout(),
        };
        if args.dry_run {
            return dry_run(&plan, &mut log);
        }
        let stop = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, Arc::clone(&stop))
                .map_err(|e| Error::io("signals", e))?;
        }
        let timeout = Duration::from_secs_f64(args.reply_timeout_s.max(0.01));
        let mut table: Box<dyn Table> = match args.backend {
            Backend::Ascii => {
                let port = args
                    .port
                    .as_ref()
                    .ok_or_else(|| Error::usage_msg("--port is needed with the ascii backend"))?;
                Box::new(Ascii::open(
                    port,
                    args.baud,
                    timeout,
                    args.retries,
                    Arc::clone(&stop),
                )?)
            }
            Backend::Manual => Box::new(Manual::new()?),
        };
        log.emit(&Event::new(now_s(), Kind::Start))?;
        let outcome = run(&plan, table.as_mut(), &mut log, &stop, args.rate_tol_dps);
        // Whatever happened: command the table to rest, and say so.
        let stopped = table.stop();
        if let Err(e) = &outcome {
            let reason = if e.kind() == gyrocal::error::Kind::Data {
                e.to_string()
            } else {
                e.what().to_string()
            };
            log.emit(&Event::abort(now_s(), reason))?;
        }
        log.emit(&Event::new(now_s(), Kind::Stop))?;
        outcome?;
        stopped
    })
}

/// Sleeps `s` seconds in steps short enough to answer a signal within 100 ms; with `watch`,
/// polls the table every half second and checks its state and rate; with `countdown`, shows
/// the seconds left on the progress bar.
fn wait(
    s: f64,
    stop: &AtomicBool,
    table: &mut dyn Table,
    watch: Option<(u8, f64, f64)>,
    countdown: Option<(&indicatif::ProgressBar, &str)>,
) -> Result<()> {
    let end = Instant::now() + Duration::from_secs_f64(s.max(0.0));
    let mut next_poll = Instant::now();
    while Instant::now() < end {
        if let Some((bar, what)) = countdown {
            bar.set_message(format!(
                "{what}, {:.1} s left",
                end.saturating_duration_since(Instant::now()).as_secs_f64()
            ));
        }
        if stop.load(Ordering::Relaxed) {
            return Err(Error::data("signal", "interrupted"));
        }
        if let Some((axis, rate, tol)) = watch
            && Instant::now() >= next_poll
        {
            let st = table.status(axis)?;
            if st.state == State::Fault {
                return Err(Error::data(format!("table axis {axis}"), "FAULT"));
            }
            if (st.rate_dps - rate).abs() > tol {
                return Err(Error::data(
                    format!("table axis {axis}"),
                    format!(
                        "rate {} deg/s, commanded {rate} (tolerance {tol})",
                        st.rate_dps
                    ),
                ));
            }
            next_poll = Instant::now() + Duration::from_millis(500);
        }
        std::thread::sleep(
            Duration::from_millis(20).min(end.saturating_duration_since(Instant::now())),
        );
    }
    Ok(())
}

fn wait_state(
    table: &mut dyn Table,
    axis: u8,
    want: State,
    timeout_s: f64,
    stop: &AtomicBool,
) -> Result<()> {
    let end = Instant::now() + Duration::from_secs_f64(timeout_s);
    loop {
        if stop.load(Ordering::Relaxed) {
            return Err(Error::data("signal", "interrupted"));
        }
        let st = table.status(axis)?;
        if st.state == State::Fault {
            return Err(Error::data(format!("table axis {axis}"), "FAULT"));
        }
        if st.state == want {
            return Ok(());
        }
        if Instant::now() > end {
            return Err(Error::data(
                format!("table axis {axis}"),
                format!("not {want:?} within {timeout_s} s"),
            ));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn run(
    plan: &Plan,
    table: &mut dyn Table,
    log: &mut Log,
    stop: &AtomicBool,
    tol: f64,
) -> Result<()> {
    table.hello()?;
    let plateaus = plan.plateaus();
    let bar = cli::progress_bar(
        plateaus.len() as u64,
        "turntable-step {bar:30} step {pos}/{len} {msg}",
    );
    for p in &plateaus {
        if let Some(b) = &bar {
            b.set_message(format!(
                "seg {} {} {} deg/s",
                p.seg,
                p.axis.name(),
                p.rate_dps
            ));
        }
        if p.first_of_step {
            start_step(plan, p, table, log, stop)?;
        }
        table.rate(p.table_axis, p.rate_dps)?;
        log.emit(&Event::plateau(
            now_s(),
            Kind::Command,
            p.seg,
            p.axis,
            p.rate_dps,
        ))?;
        wait_state(
            table,
            p.table_axis,
            State::Stable,
            plan.stable_timeout_s,
            stop,
        )?;
        let what = format!("seg {} {} {} deg/s", p.seg, p.axis.name(), p.rate_dps);
        let settling = format!("{what}: settling");
        wait(
            plan.settle_s,
            stop,
            table,
            Some((p.table_axis, p.rate_dps, tol)),
            bar.as_ref().map(|b| (b, settling.as_str())),
        )?;
        let angles = table.angles()?;
        log.emit(&Event {
            table_axis: Some(p.table_axis),
            angles_deg: angles,
            ..Event::plateau(now_s(), Kind::Settled, p.seg, p.axis, p.rate_dps)
        })?;
        let dwelling = format!("{what}: dwell");
        wait(
            plan.dwell_s,
            stop,
            table,
            Some((p.table_axis, p.rate_dps, tol)),
            bar.as_ref().map(|b| (b, dwelling.as_str())),
        )?;
        log.emit(&Event::plateau(
            now_s(),
            Kind::DwellEnd,
            p.seg,
            p.axis,
            p.rate_dps,
        ))?;
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(())
}

/// A step begins at rest: both axes stopped, then the other axis moved to the step's
/// position, if it has one.
fn start_step(
    plan: &Plan,
    p: &Plateau,
    table: &mut dyn Table,
    log: &mut Log,
    stop: &AtomicBool,
) -> Result<()> {
    table.stop()?;
    for axis in [1, 2] {
        wait_state(table, axis, State::Stopped, plan.stable_timeout_s, stop)?;
    }
    if let Some(pos) = p.position {
        table.position(pos.axis, pos.deg)?;
        log.emit(&Event {
            reason: Some(format!("POS {} {}", pos.axis, pos.deg)),
            ..Event::new(now_s(), Kind::Command)
        })?;
        wait_state(table, pos.axis, State::Stable, plan.stable_timeout_s, stop)?;
    }
    Ok(())
}

/// The timeline of the plan with instant table moves, from now.
fn dry_run(plan: &Plan, log: &mut Log) -> Result<()> {
    let mut t = now_s();
    log.emit(&Event::new(t, Kind::Start))?;
    for p in plan.plateaus() {
        log.emit(&Event::plateau(t, Kind::Command, p.seg, p.axis, p.rate_dps))?;
        t += plan.settle_s;
        log.emit(&Event::plateau(t, Kind::Settled, p.seg, p.axis, p.rate_dps))?;
        t += plan.dwell_s;
        log.emit(&Event::plateau(
            t,
            Kind::DwellEnd,
            p.seg,
            p.axis,
            p.rate_dps,
        ))?;
    }
    log.emit(&Event::new(t, Kind::Stop))?;
    cli::note(format!(
        "{} plateaus, at least {:.0} s without the table's moves",
        plan.plateaus().len(),
        t - now_s()
    ));
    Ok(())
}
