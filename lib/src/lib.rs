//! gyrocal: calibration of three-axis MEMS gyroscopes on a rate table, after Cao & Zhang,
//! "A New On-line Calibration Method Based on Three-axis MEMS Gyroscope".
//!
//! The data flow of a calibration run, one program per stage, each a thin `main` over a module
//! of this library:
//!
//! ```text
//! gyro-capture  ->  gyro-kalman  ->  gyro-fitk  ->  cal.json
//!  (wit frames)     (kalman)         (fit)            |
//!                                                      v
//! gyro-capture  ->  gyro-apply (cal)  ->  gyro-attitude (attitude)
//! ```
//!
//! - [`io`]: the record streams of the interchange contract (CSV / NDJSON, columns by name).
//! - [`cal`]: the model `w_g = M w_b + w_0` and its calibration file.
//! - [`fit`]: the 12-parameter fit of eq. (1) to plateau means, and the report's figures.
//! - [`kalman`]: the per-axis rate filter of the paper's section 2.1, with restarts at steps.
//! - [`allan`]: Allan deviation and the noise parameters that set the filter's R.
//! - [`attitude`]: initial attitude from gravity and field, quaternion update, Euler angles.
//! - [`plan`] and [`events`]: the turntable plan and the event log that delimits plateaus.
//! - [`wit`]: the instrument's serial frames (WitMotion protocol), decoder and encoder.
//! - [`sim`] and [`rig`]: the simulated table and instrument, and a rate test run on them.
//! - [`error`] and [`cli`]: the one error type and the one exit path.
//!
//! Algorithms know nothing of files or flags: each is a settings struct and an `update` step.

// Library code never unwraps user data; tests may (clippy.toml allows it there).
#![warn(clippy::unwrap_used)]

pub mod allan;
pub mod attitude;
pub mod cal;
pub mod cli;
pub mod detect;
pub mod error;
pub mod events;
pub mod ferraris;
pub mod fit;
pub mod io;
pub mod json;
pub mod kalman;
pub mod linalg;
pub mod plan;
pub mod plateau;
pub mod rig;
pub mod sim;
pub mod wit;

pub use error::{Error, Result};
