//! `diff A B`: parameter by parameter the change from A to B, its combined standard error
//! and its z-score (the change over that error), for a lab's acceptance of a new calibration
//! against the last one.

use gyrocal::params::Param;

/// One parameter's comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct Change {
    /// The part.
    pub part: &'static str,
    /// The parameter.
    pub name: String,
    /// Its unit.
    pub unit: String,
    /// In A.
    pub a: f64,
    /// In B.
    pub b: f64,
    /// `sqrt(se_a^2 + se_b^2)`, when both files state an error.
    pub std_err: Option<f64>,
}

impl Change {
    /// B less A.
    pub fn change(&self) -> f64 {
        self.b - self.a
    }

    /// The change over its combined standard error, when there is one (and it is not zero).
    pub fn z(&self) -> Option<f64> {
        self.std_err.filter(|s| *s > 0.0).map(|s| self.change() / s)
    }
}

/// The parameters both have, compared; and the parts that only one of them has.
pub fn compare(a: &[Param], b: &[Param]) -> (Vec<Change>, Vec<&'static str>, Vec<&'static str>) {
    let mut out = Vec::new();
    for p in a {
        if let Some(q) = b.iter().find(|q| q.part == p.part && q.name == p.name) {
            let std_err = match (p.std_err, q.std_err) {
                (Some(x), Some(y)) => Some(x.hypot(y)),
                _ => None,
            };
            out.push(Change {
                part: p.part,
                name: p.name.clone(),
                unit: p.unit.clone(),
                a: p.value,
                b: q.value,
                std_err,
            });
        }
    }
    let parts = |x: &[Param], y: &[Param]| {
        let mut only: Vec<&'static str> = Vec::new();
        for p in x {
            if !y.iter().any(|q| q.part == p.part) && !only.contains(&p.part) {
                only.push(p.part);
            }
        }
        only
    };
    (out, parts(a, b), parts(b, a))
}
