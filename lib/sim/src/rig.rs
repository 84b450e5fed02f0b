//! A whole rate test in simulation, in-process: the host's procedure (the one turntable-step
//! follows on a real table) run against [`crate`]'s table and instrument on one simulated
//! clock, faster than real time. Tests and `gyro-sim record` draw their data from it; the
//! samples' times and the events' times are on the same clock, as on a real host.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use crate::{AxisState, Command, Instrument, Sample, SimConfig, Table};
use gyrocal::error::{Error, Result};
use gyrocal::events::{Event, Kind};
use gyrocal::plan::Plan;

/// One simulated sample with the truth behind it.
#[derive(Debug, Clone, Copy)]
pub struct TruthSample {
    /// The host time, seconds.
    pub t: f64,
    /// What the instrument put out.
    pub sample: Sample,
    /// True body rate, deg/s.
    pub rate_dps: Vector3<f64>,
    /// True attitude, body to ENU.
    pub attitude: UnitQuaternion<f64>,
}

/// The simulated lab on one clock.
#[derive(Debug)]
pub struct Rig {
    /// The turntable.
    pub table: Table,
    /// The instrument on it.
    pub instrument: Instrument,
    dt: f64,
    start: f64,
    ticks: u64,
}

impl Rig {
    /// The lab CFG describes, the table at rest.
    pub fn new(cfg: &SimConfig) -> Result<Self> {
        Ok(Rig {
            table: Table::new(cfg.table.clone(), cfg.site.clone()),
            instrument: Instrument::new(cfg)?,
            dt: 1.0 / cfg.rate_hz,
            start: cfg.start_epoch_s,
            ticks: 0,
        })
    }

    /// The clock, host epoch seconds.
    pub fn now(&self) -> f64 {
        // From the tick count, not a running sum, so that times stay exact multiples of dt.
        self.start + self.ticks as f64 * self.dt
    }

    /// Advances one sample period and returns the new sample.
    pub fn tick(&mut self) -> TruthSample {
        self.table.advance(self.dt);
        self.ticks += 1;
        let rate = self.table.body_rate();
        let att: Rotation3<f64> = self.table.attitude();
        let sample = self.instrument.sample(rate, &att, self.dt);
        TruthSample {
            t: self.now(),
            sample,
            rate_dps: rate,
            attitude: UnitQuaternion::from_rotation_matrix(&att),
        }
    }

    /// Runs for `seconds`, handing every sample to `out`.
    pub fn run_for(&mut self, seconds: f64, out: &mut impl FnMut(&TruthSample)) {
        let n = (seconds / self.dt).round() as usize;
        for _ in 0..n {
            let s = self.tick();
            out(&s);
        }
    }

    /// Runs until `axis` reports `state`, at most `timeout_s`; false on time-out.
    pub fn run_until(
        &mut self,
        axis: u8,
        state: AxisState,
        timeout_s: f64,
        out: &mut impl FnMut(&TruthSample),
    ) -> bool {
        let start = self.now();
        while self.table.state(axis) != state {
            if self.now() - start > timeout_s {
                return false;
            }
            let s = self.tick();
            out(&s);
        }
        true
    }
}

/// Runs a plan on the simulated lab: `samples` gets every sample, `events` the log of contract
/// section 3. `rest_s` of recording at rest come first and last (a static stretch for the
/// filter's noise and the attitude's initial alignment).
pub fn run_plan(
    cfg: &SimConfig,
    plan: &Plan,
    rest_s: f64,
    samples: &mut impl FnMut(&TruthSample),
    events: &mut impl FnMut(&Event),
) -> Result<()> {
    let mut rig = Rig::new(cfg)?;
    events(&Event::new(rig.now(), Kind::Start));
    rig.run_for(rest_s, samples);
    let timeout = plan.stable_timeout_s;
    for p in plan.plateaus() {
        if p.first_of_step {
            rig.table.stop_all();
            for axis in [1, 2] {
                if !rig.run_until(axis, AxisState::Stopped, timeout, samples) {
                    return abort(&mut rig, events, "the table did not stop in time");
                }
            }
            if let Some(pos) = p.position {
                rig.table.command(pos.axis, Command::Position(pos.deg));
                events(&Event {
                    reason: Some(format!("POS {} {}", pos.axis, pos.deg)),
                    ..Event::new(rig.now(), Kind::Command)
                });
                if !rig.run_until(pos.axis, AxisState::Stable, timeout, samples) {
                    return abort(&mut rig, events, "the position move did not settle in time");
                }
            }
        }
        rig.table.command(p.table_axis, Command::Rate(p.rate_dps));
        events(&Event::plateau(
            rig.now(),
            Kind::Command,
            p.seg,
            p.axis,
            p.rate_dps,
        ));
        if !rig.run_until(p.table_axis, AxisState::Stable, timeout, samples) {
            return abort(
                &mut rig,
                events,
                format!("seg {}: no STABLE within {timeout} s", p.seg),
            );
        }
        rig.run_for(plan.settle_s, samples);
        events(&Event {
            table_axis: Some(p.table_axis),
            angles_deg: Some([rig.table.axes[0].angle_deg, rig.table.axes[1].angle_deg]),
            ..Event::plateau(rig.now(), Kind::Settled, p.seg, p.axis, p.rate_dps)
        });
        rig.run_for(plan.dwell_s, samples);
        events(&Event::plateau(
            rig.now(),
            Kind::DwellEnd,
            p.seg,
            p.axis,
            p.rate_dps,
        ));
    }
    rig.table.stop_all();
    events(&Event::new(rig.now(), Kind::Stop));
    for axis in [1, 2] {
        rig.run_until(axis, AxisState::Stopped, timeout, samples);
    }
    rig.run_for(rest_s, samples);
    Ok(())
}

fn abort(rig: &mut Rig, events: &mut impl FnMut(&Event), why: impl Into<String>) -> Result<()> {
    let why = why.into();
    events(&Event::abort(rig.now(), why.clone()));
    rig.table.stop_all();
    events(&Event::new(rig.now(), Kind::Stop));
    Err(Error::data("simulated table", why))
}

/// `seconds` of the instrument at rest on the stopped table.
pub fn run_static(
    cfg: &SimConfig,
    seconds: f64,
    samples: &mut impl FnMut(&TruthSample),
) -> Result<()> {
    let mut rig = Rig::new(cfg)?;
    rig.run_for(seconds, samples);
    Ok(())
}
