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

use serde::Deserialize;

use crate::error::{Error, Result};

/// A body axis of the instrument.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BodyAxis {
    X,
    Y,
    Z,
}

impl BodyAxis {
    pub fn index(self) -> usize {
        match self {
            BodyAxis::X => 0,
            BodyAxis::Y => 1,
            BodyAxis::Z => 2,
        }
    }

    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self.index()]
    }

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
    pub axis: u8,
    pub deg: f64,
}

/// One step of a plan.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Step {
    pub axis: BodyAxis,
    pub table_axis: u8,
    pub rates_dps: Vec<f64>,
    pub position: Option<Position>,
}

/// A whole plan. Fields beyond the fixed ones are allowed and ignored here.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Plan {
    pub max_rate_dps: f64,
    pub settle_s: f64,
    pub dwell_s: f64,
    /// Longest wait for the table to report STABLE after a command.
    #[serde(default = "default_stable_timeout_s")]
    pub stable_timeout_s: f64,
    #[serde(rename = "step")]
    pub steps: Vec<Step>,
}

fn default_stable_timeout_s() -> f64 {
    30.0
}

/// One plateau of a plan, in order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plateau {
    pub seg: u32,
    pub axis: BodyAxis,
    pub table_axis: u8,
    pub rate_dps: f64,
    /// The position move that precedes this plateau (only on a step's first plateau).
    pub position: Option<Position>,
    /// True on the first plateau of a step.
    pub first_of_step: bool,
}

impl Plan {
    /// Reads and checks a plan file; every problem is a usage error (exit 2).
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let (place, text) = crate::error::read_named_file(path)?;
        Self::from_toml_str(&text, &place)
    }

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
        }
        if self.dwell_s <= 0.0 {
            return bad("dwell_s must be more than 0".into());
        }
        if self.steps.is_empty() {
            return bad("the plan has no [[step]]".into());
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
        ];
        for (text, want) in cases {
            let e = Plan::from_toml_str(&text, "plan.toml").expect_err(want);
            assert_eq!(e.exit_code(), 2);
            assert!(e.to_string().contains(want), "got {e}, want {want}");
        }
    }
}
