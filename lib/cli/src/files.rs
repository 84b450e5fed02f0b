//! The toolkit's own files, named on the command line, read from disk; and its calibration
//! files written to stdout. The algorithms crate parses and lays out their text; reading and
//! writing happen here, so that it touches no file.
//!
//! Every file is read whole up to the settings-file bound, without a UTF-8 byte-order mark,
//! and every problem with it is a usage error (exit 2), as contract section 7 has it for a
//! file named by a flag; an event log is read line by line, and its problems are data errors
//! at their line.

use std::io::Write;
use std::path::Path;

use gyrocal::allan::NoiseReport;
use gyrocal::cal::{CalFile, Calibration};
use gyrocal::events::{self, Window};
use gyrocal::plan::Plan;
use gyrocal_core::error::{open_named_file, read_named_file};
use gyrocal_core::{Error, Result};

/// A calibration file of either kind (gyroscope, or magnetometer alone).
pub fn cal_file(path: &Path) -> Result<CalFile> {
    let (place, text) = read_named_file(path)?;
    CalFile::from_json_str(&text, &place)
}

/// A gyroscope calibration file.
pub fn calibration(path: &Path) -> Result<Calibration> {
    let (place, text) = read_named_file(path)?;
    Calibration::from_json_str(&text, &place)
}

/// A turntable plan.
pub fn plan(path: &Path) -> Result<Plan> {
    let (place, text) = read_named_file(path)?;
    Plan::from_toml_str(&text, &place)
}

/// gyro-allan's noise report.
pub fn noise_report(path: &Path) -> Result<NoiseReport> {
    let (place, text) = read_named_file(path)?;
    NoiseReport::from_json_str(&text, &place)
}

/// The plateaus of a turntable's event log, in time order.
pub fn windows(path: &Path) -> Result<Vec<Window>> {
    let f = open_named_file(path)?;
    events::parse_windows(std::io::BufReader::new(f), &path.display().to_string())
}

/// Writes a file's text to stdout, as a fitting program ends.
pub fn write_stdout(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(|e| Error::io("<stdout>", e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use gyrocal_core::error::Kind;

    #[test]
    fn a_file_that_is_not_there_or_is_a_folder_is_a_usage_error_naming_it() {
        let dir = gyrotest::scratch("cli-files");
        let missing = dir.join("missing.json");
        for e in [
            cal_file(&missing).unwrap_err(),
            calibration(&dir).unwrap_err(),
            plan(&missing).unwrap_err(),
            noise_report(&missing).unwrap_err(),
            windows(&missing).unwrap_err(),
        ] {
            assert_eq!(e.kind(), Kind::Usage, "{e}");
            assert!(e.to_string().contains(dir.to_str().unwrap()), "{e}");
        }
    }

    #[test]
    fn an_event_log_is_read_from_its_file_with_its_lines_named() {
        let dir = gyrotest::scratch("cli-files-log");
        let log = dir.join("events.ndjson");
        std::fs::write(
            &log,
            concat!(
                "{\"t\":1.0,\"event\":\"settled\",\"seg\":0,\"axis\":\"z\",\"rate\":10.0}\n",
                "{\"t\":3.0,\"event\":\"dwell_end\",\"seg\":0,\"axis\":\"z\",\"rate\":10.0}\n",
                "{\"t\":2.0,\"event\":\"stop\"}\n",
            ),
        )
        .unwrap();
        let e = windows(&log).unwrap_err();
        assert_eq!(e.kind(), Kind::Data);
        assert!(e.to_string().contains("events.ndjson:3:"), "{e}");
    }
}
