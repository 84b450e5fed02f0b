//! gyrocal-core: what every crate of the toolkit shares.
//!
//! - [`Error`] and [`Result`]: the one error type, a place (`<stdin>:12`, `cal.json`, `seg 3`)
//!   and a message, and whose fault it is (the data's or the usage's).
//! - [`json`]: JSON read strictly (a key given twice is refused), for records and for files.
//! - [`shown`]: text from a file, escaped and cut to a length fit for a message.
//! - [`error::read_named_file`] and [`error::open_named_file`]: files named on the command line,
//!   whose faults are usage errors.

#![warn(missing_docs)]

// Library code never unwraps user data; tests may (clippy.toml allows it there).

pub mod error;
pub mod json;
pub mod numbers;
pub mod text;

pub use error::{Error, Kind, Result};
pub use text::{clipped, shown, shown_bytes};
