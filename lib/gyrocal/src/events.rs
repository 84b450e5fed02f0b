//! The turntable event log of contract section 3 (NDJSON), and plateaus found from it.
//!
//! A sample belongs to plateau `seg` when `settled.t <= t < dwell_end.t` for that `seg`.

use std::io::BufRead;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::plan::BodyAxis;

/// The kinds of event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// The run began.
    Start,
    /// The table was commanded to a plateau.
    Command,
    /// The table reached the plateau's rate: the dwell begins.
    Settled,
    /// The dwell ended: the plateau is over.
    DwellEnd,
    /// The run ended and the table was commanded to rest.
    Stop,
    /// The run was stopped early (a signal, a fault); `reason` says why.
    Abort,
}

/// One line of the log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Host time, seconds (the clock the records are stamped with).
    pub t: f64,
    /// What happened.
    pub event: Kind,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    /// The plateau's seg number, on plateau events.
    pub seg: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    /// The body axis turned about (`x`, `y` or `z`), on plateau events.
    pub axis: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    /// The plateau's rate, deg/s, on plateau events.
    pub rate: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    /// Why the run was aborted, on `abort`.
    pub reason: Option<String>,
    /// On `settled`: the table axis that turns (1 inner, 2 outer). An extension of contract
    /// section 3, which readers that do not know it ignore.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub table_axis: Option<u8>,
    /// On `settled`: both axes' angles, degrees, as the table reported them (for Earth-rate
    /// removal). The same kind of extension.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub angles_deg: Option<[f64; 2]>,
}

impl Event {
    /// An event of KIND at T with no plateau.
    pub fn new(t: f64, event: Kind) -> Self {
        Event {
            t,
            event,
            seg: None,
            axis: None,
            rate: None,
            reason: None,
            table_axis: None,
            angles_deg: None,
        }
    }

    /// An event of a plateau: its seg, axis and rate.
    pub fn plateau(t: f64, event: Kind, seg: u32, axis: BodyAxis, rate: f64) -> Self {
        Event {
            t,
            event,
            seg: Some(seg),
            axis: Some(axis.name().to_string()),
            rate: Some(rate),
            reason: None,
            table_axis: None,
            angles_deg: None,
        }
    }

    /// An `abort` at T, saying why.
    pub fn abort(t: f64, reason: impl Into<String>) -> Self {
        Event {
            reason: Some(reason.into()),
            ..Event::new(t, Kind::Abort)
        }
    }

    /// The NDJSON line, without the newline.
    pub fn to_line(&self) -> String {
        // An Event is plain data with finite numbers: serialising it cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// A plateau as the log delimits it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// The plateau's seg number.
    pub seg: u32,
    /// The body axis turned about.
    pub axis: BodyAxis,
    /// The plateau's rate, deg/s.
    pub rate_dps: f64,
    /// When the dwell began (the `settled` event), host seconds.
    pub start_t: f64,
    /// When it ended (the `dwell_end` event), host seconds.
    pub end_t: f64,
    /// From the `settled` event, when the log has them: the turning table axis and both
    /// angles at `start_t`.
    pub table_axis: Option<u8>,
    /// The angles of both table axes, degrees, from the `settled` event.
    pub angles_deg: Option<[f64; 2]>,
}

/// Reads an event log and returns its plateaus in time order. The log must be one a run could
/// have written: events in time order, one plateau at a time, each `seg` once. A `settled`
/// without its `dwell_end` gives no plateau when the run was aborted (an `abort` follows it);
/// without an abort it is an error, since the log was cut short or put together by hand.
///
/// LOG is the log's text, line by line; `place` names it in errors.
pub fn parse_windows(log: impl BufRead, place: &str) -> Result<Vec<Window>> {
    let mut log_so_far = LogSoFar {
        open: None,
        seen: std::collections::HashMap::new(),
        last_t: f64::NEG_INFINITY,
        windows: Vec::new(),
    };
    for (i, line) in log.lines().enumerate() {
        let at = format!("{place}:{}", i + 1);
        let line = line.map_err(|e| Error::io(at.clone(), e))?;
        if line.trim().is_empty() {
            continue;
        }
        // A key twice is refused, as in every JSON the toolkit reads.
        let value = crate::json::parse(&line)
            .map_err(|e| Error::data(&at, format!("not an event: {}", crate::json::message(&e))))?;
        let ev: Event = serde_json::from_value(value)
            .map_err(|e| Error::data(&at, format!("not an event: {e}")))?;
        log_so_far
            .event(ev, i + 1)
            .map_err(|what| Error::data(&at, what))?;
    }
    if let Some(o) = log_so_far.open {
        return Err(Error::data(
            format!("{place}:{}", o.line),
            format!(
                "seg {} settles here and has no dwell_end (and no abort follows): the log is incomplete",
                o.seg
            ),
        ));
    }
    Ok(log_so_far.windows)
}

/// The plateau open in a log: its seg, where it began (line, t) and what it is.
struct Open {
    seg: u32,
    line: usize,
    t: f64,
    axis: BodyAxis,
    rate: f64,
    table_axis: Option<u8>,
    angles_deg: Option<[f64; 2]>,
}

/// What the lines of a log read so far have told.
struct LogSoFar {
    open: Option<Open>,
    /// The line each seg settled on.
    seen: std::collections::HashMap<u32, usize>,
    last_t: f64,
    windows: Vec<Window>,
}

impl LogSoFar {
    /// The event EV of line LINE; what is wrong with it, if anything.
    fn event(&mut self, ev: Event, line: usize) -> std::result::Result<(), String> {
        if !ev.t.is_finite() {
            return Err("t is not finite".into());
        }
        if ev.t < self.last_t {
            return Err(format!(
                "t = {} is before the previous event's {}: the log is not in time order",
                ev.t, self.last_t
            ));
        }
        self.last_t = ev.t;
        match ev.event {
            Kind::Settled => self.settled(ev, line),
            Kind::DwellEnd => self.dwell_end(ev),
            // An aborted plateau gives no window: its dwell was not held to the end.
            Kind::Abort => {
                self.open = None;
                Ok(())
            }
            Kind::Start | Kind::Command | Kind::Stop => Ok(()),
        }
    }

    fn settled(&mut self, ev: Event, line: usize) -> std::result::Result<(), String> {
        let (Some(seg), Some(axis), Some(rate)) = (ev.seg, ev.axis.as_deref(), ev.rate) else {
            return Err("a settled event needs seg, axis and rate".into());
        };
        let axis =
            BodyAxis::parse(axis).ok_or_else(|| format!("axis {axis:?} is not x, y or z"))?;
        if !rate.is_finite() {
            return Err("rate is not finite".into());
        }
        if let Some(o) = &self.open {
            return Err(format!(
                "seg {seg} settles while seg {} (settled on line {}) has not ended: plateaus must not overlap",
                o.seg, o.line
            ));
        }
        if let Some(first) = self.seen.insert(seg, line) {
            return Err(format!(
                "seg {seg} settles a second time (first on line {first})"
            ));
        }
        self.open = Some(Open {
            seg,
            line,
            t: ev.t,
            axis,
            rate,
            table_axis: ev.table_axis,
            angles_deg: ev.angles_deg,
        });
        Ok(())
    }

    fn dwell_end(&mut self, ev: Event) -> std::result::Result<(), String> {
        let seg = ev.seg.ok_or("a dwell_end event needs seg")?;
        let o = self
            .open
            .take()
            .filter(|o| o.seg == seg)
            .ok_or_else(|| format!("dwell_end of seg {seg} without its settled"))?;
        if ev.t <= o.t {
            return Err(format!("dwell_end of seg {seg} is not after its settled"));
        }
        self.windows.push(Window {
            seg,
            axis: o.axis,
            rate_dps: o.rate,
            start_t: o.t,
            end_t: ev.t,
            table_axis: o.table_axis,
            angles_deg: o.angles_deg,
        });
        Ok(())
    }
}

/// Finds the plateau of sample times in order, in one pass.
#[derive(Debug, Clone)]
pub struct Labeller {
    windows: Vec<Window>,
    next: usize,
    last_t: f64,
}

/// A sample time before the one labelled last: [`Labeller`] needs records in time order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeGoesBack {
    /// The time labelled last, seconds.
    pub last_t: f64,
    /// The time that came after it, seconds.
    pub t: f64,
}

impl std::fmt::Display for TimeGoesBack {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "time goes back ({} then {}); plateaus from an event log need records in time order",
            self.last_t, self.t
        )
    }
}

impl Labeller {
    /// `windows` in time order, as [`parse_windows`] returns them.
    pub fn new(windows: Vec<Window>) -> Self {
        Labeller {
            windows,
            next: 0,
            last_t: f64::NEG_INFINITY,
        }
    }

    /// The plateau of time `t`, if any; an error if `t` is before the last time given.
    pub fn label(&mut self, t: f64) -> std::result::Result<Option<&Window>, TimeGoesBack> {
        if t < self.last_t {
            return Err(TimeGoesBack {
                last_t: self.last_t,
                t,
            });
        }
        self.last_t = t;
        while self.next < self.windows.len() && self.windows[self.next].end_t <= t {
            self.next += 1;
        }
        Ok(self.windows.get(self.next).filter(|w| w.start_t <= t))
    }
}

/// The median of the first 100,000 positive intervals between successive sample times: the
/// nominal sampling interval of a recording, robust to the odd gap or duplicate.
pub fn median_interval(times: &[f64]) -> Option<f64> {
    let mut d: Vec<f64> = times
        .windows(2)
        .take(100_000)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(d[d.len() / 2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_round_trip_and_delimit_plateaus() {
        let lines = [
            Event::new(0.0, Kind::Start),
            Event::plateau(1.0, Kind::Command, 0, BodyAxis::Z, -100.0),
            Event::plateau(3.0, Kind::Settled, 0, BodyAxis::Z, -100.0),
            Event::plateau(13.0, Kind::DwellEnd, 0, BodyAxis::Z, -100.0),
            Event::plateau(16.0, Kind::Settled, 1, BodyAxis::X, 20.0),
            Event::abort(17.0, "SIGINT"),
            Event::new(17.05, Kind::Stop),
        ];
        let text: String = lines.iter().map(|e| e.to_line() + "\n").collect();
        assert!(text.starts_with("{\"t\":0.0,\"event\":\"start\"}\n{\"t\":1.0,\"event\":\"command\",\"seg\":0,\"axis\":\"z\",\"rate\":-100.0}\n"));
        let w = parse_windows(text.as_bytes(), "events.ndjson").unwrap();
        assert_eq!(
            w,
            [Window {
                seg: 0,
                axis: BodyAxis::Z,
                rate_dps: -100.0,
                start_t: 3.0,
                end_t: 13.0,
                table_axis: None,
                angles_deg: None,
            }]
        );
        let mut l = Labeller::new(w);
        assert!(l.label(2.9).unwrap().is_none());
        assert_eq!(l.label(3.0).unwrap().map(|w| w.seg), Some(0));
        assert!(
            l.label(13.0).unwrap().is_none(),
            "dwell_end itself is outside"
        );
        assert_eq!(
            l.label(12.0).unwrap_err(),
            TimeGoesBack {
                last_t: 13.0,
                t: 12.0
            }
        );
    }

    /// Logs no run could have written are refused, naming the line.
    #[test]
    fn logs_no_run_could_write_are_refused() {
        let settled = |t: f64, seg: u32| Event::plateau(t, Kind::Settled, seg, BodyAxis::Z, 10.0);
        let end = |t: f64, seg: u32| Event::plateau(t, Kind::DwellEnd, seg, BodyAxis::Z, 10.0);
        let cases: Vec<(Vec<String>, &str)> = vec![
            (
                vec![
                    settled(1.0, 0).to_line(),
                    settled(2.0, 1).to_line(),
                    end(3.0, 0).to_line(),
                    end(4.0, 1).to_line(),
                ],
                "log.ndjson:2: seg 1 settles while seg 0 (settled on line 1) has not ended: plateaus must not overlap",
            ),
            (
                vec![
                    settled(1.0, 0).to_line(),
                    end(3.0, 0).to_line(),
                    settled(4.0, 1).to_line(),
                ],
                "log.ndjson:3: seg 1 settles here and has no dwell_end (and no abort follows)",
            ),
            (
                vec![settled(5.0, 0).to_line(), end(3.0, 0).to_line()],
                "log.ndjson:2: t = 3 is before the previous event's 5: the log is not in time order",
            ),
            (
                vec![
                    settled(1.0, 0).to_line(),
                    end(2.0, 0).to_line(),
                    settled(3.0, 0).to_line(),
                    end(4.0, 0).to_line(),
                ],
                "log.ndjson:3: seg 0 settles a second time (first on line 1)",
            ),
            (
                vec![
                    r#"{"t":1,"event":"settled","seg":0,"seg":1,"axis":"z","rate":5}"#.to_string(),
                ],
                "log.ndjson:1: not an event: key \"seg\" appears twice",
            ),
        ];
        for (lines, want) in cases {
            let text = lines.join("\n") + "\n";
            let e = parse_windows(text.as_bytes(), "log.ndjson").expect_err(want);
            assert_eq!(e.kind(), crate::error::Kind::Data);
            assert!(
                e.to_string().ends_with(want) || e.to_string().contains(want),
                "got {e}\nwant {want}"
            );
        }
    }
}
