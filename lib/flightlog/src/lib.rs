//! gyrocal-flightlog: the logs of flight controllers read message by message, with nothing
//! of their tools installed.
//!
//! | format | module | written by |
//! |---|---|---|
//! | ULog | [`ulog`] | PX4 |
//! | DataFlash (`.bin`) | [`dataflash`] | ArduPilot |
//!
//! Both are self-describing: the log states its messages' formats, and each reader turns
//! them into fields at offsets that the caller looks up by name. Nothing a length field
//! states is allocated before it is checked against what the format allows; a damaged log is
//! an error after every message before the damage was handed over, and a log that ends
//! inside its last message (a flight cut at power-off) says so apart from damage.

#![warn(missing_docs)]

pub mod dataflash;
mod input;
pub mod ulog;
pub mod write;
