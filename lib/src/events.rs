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
    Start,
    Command,
    Settled,
    DwellEnd,
    Stop,
    Abort,
}

/// One line of the log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub t: f64,
    pub event: Kind,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub seg: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub axis: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub rate: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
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
    pub seg: u32,
    pub axis: BodyAxis,
    pub rate_dps: f64,
    pub start_t: f64,
    pub end_t: f64,
    /// From the `settled` event, when the log has them: the turning table axis and both
    /// angles at `start_t`.
    pub table_axis: Option<u8>,
    pub angles_deg: Option<[f64; 2]>,
}

/// Reads an event log and returns its plateaus in time order. A `settled` without its
/// `dwell_end` (an aborted run) gives no plateau.
pub fn read_windows(path: &std::path::Path) -> Result<Vec<Window>> {
    let place = path.display().to_string();
    let f = std::fs::File::open(path).map_err(|e| Error::io(place.clone(), e).into_usage())?;
    type Open = (f64, BodyAxis, f64, Option<u8>, Option<[f64; 2]>);
    let mut open: std::collections::HashMap<u32, Open> = Default::default();
    let mut out = Vec::new();
    for (i, line) in std::io::BufReader::new(f).lines().enumerate() {
        let at = format!("{place}:{}", i + 1);
        let line = line.map_err(|e| Error::io(at.clone(), e))?;
        if line.trim().is_empty() {
            continue;
        }
        let ev: Event = serde_json::from_str(&line)
            .map_err(|e| Error::data(&at, format!("not an event: {e}")))?;
        if !ev.t.is_finite() {
            return Err(Error::data(&at, "t is not finite"));
        }
        match ev.event {
            Kind::Settled => {
                let (Some(seg), Some(axis), Some(rate)) = (ev.seg, ev.axis.as_deref(), ev.rate)
                else {
                    return Err(Error::data(&at, "a settled event needs seg, axis and rate"));
                };
                let axis = BodyAxis::parse(axis)
                    .ok_or_else(|| Error::data(&at, format!("axis {axis:?} is not x, y or z")))?;
                open.insert(seg, (ev.t, axis, rate, ev.table_axis, ev.angles_deg));
            }
            Kind::DwellEnd => {
                let seg = ev
                    .seg
                    .ok_or_else(|| Error::data(&at, "a dwell_end event needs seg"))?;
                let (start_t, axis, rate_dps, table_axis, angles_deg) =
                    open.remove(&seg).ok_or_else(|| {
                        Error::data(&at, format!("dwell_end of seg {seg} without its settled"))
                    })?;
                if ev.t <= start_t {
                    return Err(Error::data(
                        &at,
                        format!("dwell_end of seg {seg} is not after its settled"),
                    ));
                }
                out.push(Window {
                    seg,
                    axis,
                    rate_dps,
                    start_t,
                    end_t: ev.t,
                    table_axis,
                    angles_deg,
                });
            }
            _ => {}
        }
    }
    out.sort_by(|a, b| a.start_t.total_cmp(&b.start_t));
    Ok(out)
}

/// Finds the plateau of sample times in order, in one pass (times must not go back).
#[derive(Debug, Clone)]
pub struct Labeller {
    windows: Vec<Window>,
    next: usize,
}

impl Labeller {
    pub fn new(windows: Vec<Window>) -> Self {
        Labeller { windows, next: 0 }
    }

    /// The plateau of time `t`, if any.
    pub fn label(&mut self, t: f64) -> Option<&Window> {
        while self.next < self.windows.len() && self.windows[self.next].end_t <= t {
            self.next += 1;
        }
        self.windows.get(self.next).filter(|w| w.start_t <= t)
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
        let dir = std::env::temp_dir().join(format!("gyrocal-events-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("events.ndjson");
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
        std::fs::write(&path, text).unwrap();
        let w = read_windows(&path).unwrap();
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
        assert!(l.label(2.9).is_none());
        assert_eq!(l.label(3.0).map(|w| w.seg), Some(0));
        assert!(l.label(13.0).is_none(), "dwell_end itself is outside");
        let _ = std::fs::remove_dir_all(dir);
    }
}
