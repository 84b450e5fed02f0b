//! `static --ulog`: a static recording as PX4's logger writes the topics of a thermal
//! calibration, so that PX4's tools and gyro-import can be tried on it.

use gyrocal_flightlog::write::ULogWriter;
use gyrocal_sim::rig::TruthSample;

/// m/s^2 per g.
const STANDARD_GRAVITY: f64 = 9.80665;

/// Device ids as PX4 gives them (bus, address and driver packed): any fixed numbers do.
const GYRO_ID: u32 = 2_490_378;
const ACCEL_ID: u32 = 2_490_890;
const BARO_ID: u32 = 6_620_190;

/// The log being written: `sensor_gyro` (rad/s) and `sensor_accel` (m/s^2) of instance 0
/// at every sample, with the die temperature, and `sensor_baro` (a constant pressure) at a
/// tenth of the rate, as PX4's thermal-calibration logging profile records them.
#[derive(Debug)]
pub struct Log {
    w: ULogWriter<Vec<u8>>,
    n: u64,
    buf: Vec<u8>,
}

impl Log {
    /// A log with its formats and subscriptions written.
    pub fn new() -> std::io::Result<Log> {
        let mut w = ULogWriter::new(Vec::new(), 0)?;
        w.format("sensor_gyro:uint64_t timestamp;uint64_t timestamp_sample;uint32_t device_id;float x;float y;float z;float temperature;uint32_t error_count;uint8_t samples;uint8_t[7] _padding0;")?;
        w.format("sensor_accel:uint64_t timestamp;uint64_t timestamp_sample;uint32_t device_id;float x;float y;float z;float temperature;uint32_t error_count;uint8_t[3] clip_counter;uint8_t samples;uint8_t[4] _padding0;")?;
        w.format("sensor_baro:uint64_t timestamp;uint64_t timestamp_sample;uint32_t device_id;float pressure;float temperature;uint32_t error_count;")?;
        w.subscribe(0, 0, "sensor_gyro")?;
        w.subscribe(1, 0, "sensor_accel")?;
        w.subscribe(2, 0, "sensor_baro")?;
        Ok(Log {
            w,
            n: 0,
            buf: Vec::with_capacity(64),
        })
    }

    /// One sample: the gyro read as deg/s and the accelerometer as g (a driver's units, which
    /// a config whose matrices are the identity gives), written in PX4's.
    pub fn push(&mut self, s: &TruthSample) -> std::io::Result<()> {
        let us = (s.t * 1e6).round().max(0.0) as u64;
        let x = &s.sample;
        let temp = x.temp_c as f32;
        let b = &mut self.buf;
        let head = |b: &mut Vec<u8>, id: u32| {
            b.clear();
            b.extend(us.to_le_bytes());
            b.extend(us.to_le_bytes());
            b.extend(id.to_le_bytes());
        };
        head(b, GYRO_ID);
        for v in x.gyro {
            b.extend((v.to_radians() as f32).to_le_bytes());
        }
        b.extend(temp.to_le_bytes());
        b.extend(0u32.to_le_bytes());
        b.push(1);
        self.w.data(0, b)?;
        head(b, ACCEL_ID);
        for v in x.accel_g {
            b.extend(((v * STANDARD_GRAVITY) as f32).to_le_bytes());
        }
        b.extend(temp.to_le_bytes());
        b.extend(0u32.to_le_bytes());
        b.extend([0, 0, 0, 1]);
        self.w.data(1, b)?;
        if self.n.is_multiple_of(10) {
            head(b, BARO_ID);
            b.extend(101_325.0f32.to_le_bytes());
            b.extend(temp.to_le_bytes());
            b.extend(0u32.to_le_bytes());
            self.w.data(2, b)?;
        }
        self.n += 1;
        Ok(())
    }

    /// The log's bytes.
    pub fn finish(self) -> std::io::Result<Vec<u8>> {
        self.w.finish()
    }
}
