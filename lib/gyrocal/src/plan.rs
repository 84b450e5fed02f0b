//! The turntable plan of contract section 5, and its safety check.
//!
//! A plan is a list of steps; each step turns one table axis through a list of rates while a
//! body axis of the instrument lies along it, after optionally moving the other table axis to
//! an angle. Plateaus are numbered `seg` = 0, 1, 2, ... in plan order.
//!
//! ```
//! let plan = gyrocal::plan::Plan::from_toml_str(r#"
//!     max_rate_dps = 200.0
//!     settle_s = 2.0
//!     dwell_s = 10.0
//!     [[step]]
//!     axis = "z"
//!     table_axis = 1
//!     rates_dps = [-100.0, 100.0]
//! "#, "plan.toml").unwrap();
//! assert_eq!(plan.plateaus().len(), 2);
//! ```

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A body axis of the instrument.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BodyAxis {
    /// The body x axis.
    X,
    /// The body y axis.
    Y,
    /// The body z axis.
    Z,
}

impl BodyAxis {
    /// The axis as an index: x 0, y 1, z 2.
    pub fn index(self) -> usize {
        match self {
            BodyAxis::X => 0,
            BodyAxis::Y => 1,
            BodyAxis::Z => 2,
        }
    }

    /// The axis's name as files write it: `x`, `y` or `z`.
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self.index()]
    }

    /// The axis named S (`x`, `y` or `z`), if it is one.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "x" => Some(BodyAxis::X),
            "y" => Some(BodyAxis::Y),
            "z" => Some(BodyAxis::Z),
            _ => None,
        }
    }
}

/// Move a table axis to an angle (and hold it) before a step.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Position {
    /// The table axis to move: 1 inner, 2 outer.
    pub axis: u8,
    /// The angle to move it to, degrees.
    pub deg: f64,
}

/// One step of a plan.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// The body axis that turns about the turning table axis.
    pub axis: BodyAxis,
    /// The table axis that turns: 1 inner, 2 outer.
    pub table_axis: u8,
    /// The rates to hold in turn, deg/s.
    pub rates_dps: Vec<f64>,
    /// Where to put the other table axis first, if anywhere.
    pub position: Option<Position>,
}

/// A whole plan: the fixed fields of contract section 5 and `stable_timeout_s`. A key it does
/// not know is refused, naming it (a misspelt `dwel_s` must not leave the default in force).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// The fastest rate the table may be asked for, deg/s.
    pub max_rate_dps: f64,
    /// How long the table settles after each change of rate before the dwell, seconds.
    pub settle_s: f64,
    /// How long each plateau is held and recorded, seconds.
    pub dwell_s: f64,
    /// Longest wait for the table to report STABLE after a command.
    #[serde(default = "default_stable_timeout_s")]
    pub stable_timeout_s: f64,
    #[serde(rename = "step")]
    /// The steps, in order.
    pub steps: Vec<Step>,
}

fn default_stable_timeout_s() -> f64 {
    30.0
}

/// The longest settle, dwell and STABLE wait a plan may ask for: a day. A longer one is a typo
/// (`dwell_s = 1e300`) that would hold the table, and fill the disk with samples, for ever.
pub const MAX_HOLD_S: f64 = 86_400.0;

/// The most plateaus a plan may have: a full rate test is a few dozen, a fine sweep of every
/// deg/s from -1000 to 1000 about three axes six thousand.
pub const MAX_PLATEAUS: usize = 10_000;

/// The most a plan may take in all, settle and dwell summed over its plateaus: a week.
pub const MAX_PLAN_S: f64 = 7.0 * 86_400.0;

/// One plateau of a plan, in order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plateau {
    /// Its seg number, counting from 0 over the whole plan.
    pub seg: u32,
    /// The body axis turned about.
    pub axis: BodyAxis,
    /// The table axis that turns.
    pub table_axis: u8,
    /// The rate held, deg/s.
    pub rate_dps: f64,
    /// The position move that precedes this plateau (only on a step's first plateau).
    pub position: Option<Position>,
    /// True on the first plateau of a step.
    pub first_of_step: bool,
}

impl Plan {
    /// Parses and checks a plan; `place` names it in errors.
    pub fn from_toml_str(text: &str, place: &str) -> Result<Self> {
        let plan: Plan = toml::from_str(text)
            .map_err(|e| Error::usage(place, format!("not a valid plan: {}", e.message())))?;
        plan.check(place)?;
        Ok(plan)
    }

    /// The safety check, before anything moves: every rate within `max_rate_dps`, sensible
    /// times, table axes that exist, a position on the axis that does not turn.
    pub fn check(&self, place: &str) -> Result<()> {
        let bad = |what: String| Err(Error::usage(place, what));
        if !(self.max_rate_dps.is_finite() && self.max_rate_dps > 0.0) {
            return bad(format!(
                "max_rate_dps must be a positive number, not {}",
                self.max_rate_dps
            ));
        }
        for (name, v) in [
            ("settle_s", self.settle_s),
            ("dwell_s", self.dwell_s),
            ("stable_timeout_s", self.stable_timeout_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("{name} must be a number of seconds >= 0, not {v}"));
            }
            if v > MAX_HOLD_S {
                return bad(format!(
                    "{name} = {v:e} s is longer than a day (the limit is {MAX_HOLD_S} s)"
                ));
            }
        }
        if self.dwell_s <= 0.0 {
            return bad("dwell_s must be more than 0".into());
        }
        if self.steps.is_empty() {
            return bad("the plan has no [[step]]".into());
        }
        let plateaus: usize = self.steps.iter().map(|s| s.rates_dps.len()).sum();
        if plateaus > MAX_PLATEAUS {
            return bad(format!(
                "{plateaus} plateaus; a plan may have at most {MAX_PLATEAUS}"
            ));
        }
        let total_s = plateaus as f64 * (self.settle_s + self.dwell_s);
        if total_s > MAX_PLAN_S {
            return bad(format!(
                "the plan holds its plateaus for {:.0} s in all (settle_s + dwell_s per plateau); the limit is a week, {MAX_PLAN_S} s",
                total_s
            ));
        }
        for (i, s) in self.steps.iter().enumerate() {
            let at = format!("step {}", i + 1);
            if !matches!(s.table_axis, 1 | 2) {
                return bad(format!(
                    "{at}: table_axis must be 1 (inner) or 2 (outer), not {}",
                    s.table_axis
                ));
            }
            if s.rates_dps.is_empty() {
                return bad(format!("{at}: rates_dps is empty"));
            }
            for r in &s.rates_dps {
                if !r.is_finite() || r.abs() > self.max_rate_dps {
                    return bad(format!(
                        "{at}: rate {r} deg/s exceeds max_rate_dps = {} (the plan is refused before anything moves)",
                        self.max_rate_dps
                    ));
                }
            }
            if let Some(p) = s.position {
                if !matches!(p.axis, 1 | 2) || p.axis == s.table_axis {
                    return bad(format!(
                        "{at}: position.axis must be the table axis that does not turn ({})",
                        3 - s.table_axis
                    ));
                }
                if !p.deg.is_finite() || p.deg.abs() > 360.0 {
                    return bad(format!(
                        "{at}: position.deg must be within +-360, not {}",
                        p.deg
                    ));
                }
            }
        }
        Ok(())
    }

    /// The plateaus in order, numbered from 0.
    pub fn plateaus(&self) -> Vec<Plateau> {
        let mut out = Vec::new();
        for s in &self.steps {
            for (j, &r) in s.rates_dps.iter().enumerate() {
                out.push(Plateau {
                    seg: out.len() as u32,
                    axis: s.axis,
                    table_axis: s.table_axis,
                    rate_dps: r,
                    position: if j == 0 { s.position } else { None },
                    first_of_step: j == 0,
                });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"
        max_rate_dps = 200.0
        settle_s = 2.0
        dwell_s = 10.0
        [[step]]
        axis = "z"
        table_axis = 1
        rates_dps = [-100.0, 100.0]
        [[step]]
        axis = "x"
        table_axis = 2
        position = { axis = 1, deg = 0.0 }
        rates_dps = [-100.0, 100.0]
    "#;

    #[test]
    fn plateaus_are_numbered_in_plan_order() {
        let p = Plan::from_toml_str(OK, "p").unwrap();
        let segs: Vec<_> = p
            .plateaus()
            .iter()
            .map(|q| (q.seg, q.axis, q.rate_dps, q.position.is_some()))
            .collect();
        assert_eq!(
            segs,
            [
                (0, BodyAxis::Z, -100.0, false),
                (1, BodyAxis::Z, 100.0, false),
                (2, BodyAxis::X, -100.0, true),
                (3, BodyAxis::X, 100.0, false)
            ]
        );
    }

    #[test]
    fn unsafe_or_malformed_plans_are_refused() {
        let cases = [
            (
                OK.replace(
                    "100.0, 100.0]\n        [[step]]\n        axis = \"x\"",
                    "100.0, 250.0]\n        [[step]]\n        axis = \"x\"",
                ),
                "step 1: rate 250 deg/s exceeds max_rate_dps = 200",
            ),
            (
                OK.replace("table_axis = 1", "table_axis = 3"),
                "table_axis must be 1 (inner) or 2 (outer)",
            ),
            (
                OK.replace("dwell_s = 10.0", "dwell_s = -1.0"),
                "dwell_s must be",
            ),
            (
                OK.replace("axis = 1, deg", "axis = 2, deg"),
                "step 2: position.axis must be the table axis that does not turn (1)",
            ),
            (
                OK.replace("axis = \"z\"", "axis = \"w\""),
                "not a valid plan",
            ),
            (
                "max_rate_dps = 200.0\nsettle_s = 1.0\ndwell_s = 1.0\nstep = []\n".to_string(),
                "the plan has no [[step]]",
            ),
            // Typos that must not pass.
            (
                OK.replace("dwell_s = 10.0", "dwell_s = 10.0\ndwel_s = 20.0"),
                "unknown field `dwel_s`",
            ),
            (
                OK.replace("table_axis = 1", "table_axis = 1\nrate_dps = [5.0]"),
                "unknown field `rate_dps`",
            ),
            (
                OK.replace("axis = 1, deg", "axis = 1, degs"),
                "unknown field `degs`",
            ),
            (
                OK.replace("dwell_s = 10.0", "dwell_s = 1e300"),
                "dwell_s = 1e300 s is longer than a day (the limit is 86400 s)",
            ),
            (
                OK.replace("settle_s = 2.0", "settle_s = 86401.0"),
                "settle_s = 8.6401e4 s is longer than a day",
            ),
            (
                // Eight plateaus of 80,002 s each: every hold within a day, the whole over a week.
                OK.replace("dwell_s = 10.0", "dwell_s = 80000.0").replace(
                    "rates_dps = [-100.0, 100.0]",
                    "rates_dps = [-100.0, -50.0, 50.0, 100.0]",
                ),
                "the limit is a week, 604800 s",
            ),
            (
                format!(
                    "max_rate_dps = 200.0\nsettle_s = 0.0\ndwell_s = 1.0\n[[step]]\naxis = \"z\"\ntable_axis = 1\nrates_dps = [{}]\n",
                    vec!["1.0"; MAX_PLATEAUS + 1].join(",")
                ),
                "10001 plateaus; a plan may have at most 10000",
            ),
        ];
        for (text, want) in cases {
            let e = Plan::from_toml_str(&text, "plan.toml").expect_err(want);
            assert_eq!(e.kind(), crate::error::Kind::Usage);
            assert!(e.to_string().contains(want), "got {e}, want {want}");
        }
    }
}
