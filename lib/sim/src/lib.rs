//! gyrocal-sim, the simulated lab: a dual-axis turntable carrying an attitude instrument, and
//! ([`rig`]) a plan run on them. No algorithm of `gyrocal` imports this crate; tests and the
//! `gyro-sim` program check the algorithms against the truth it knows.
//!
//! Geometry. The outer table axis 2 is horizontal and points east; the inner axis 1 is
//! perpendicular to it and carries the instrument with body z along axis 1. With both axes at
//! 0 the instrument is level with body x east and body y north (the identity attitude), and
//! the body-to-ENU rotation is `C = Rx(angle2) Rz(angle1)`. Axis 2 seen from the body is
//! `(cos a1, -sin a1, 0)`: body x at a1 = 0 and body y at a1 = -90 deg, so one mounting
//! presents every body axis to a rate axis.
//!
//! Instrument (all noise input-referred, in deg/s, and so through the scale):
//! `w_g = M (w_b + n_white + b_gm + b_rrw) + w_0`, rounded to whole counts and saturated, with
//! `n_white` white (angle random walk), `b_gm` a first-order Gauss-Markov bias (bias
//! instability) and `b_rrw` a random walk (rate random walk). Accelerometer: `C^T (0, 0, 1)` g
//! plus bias and noise; magnetometer: `S C^T m_n` (S the soft iron) plus a hard-iron offset
//! and noise; temperature constant plus noise. The same seed gives the same samples (ChaCha12).
//!
//! Table axes follow their rate command as a damped second-order loop with an acceleration
//! limit (so a step overshoots and settles), carry a small rate ripple, and report STABLE once
//! within a tolerance for a hold time, as the reference protocol's STATUS says.

#![warn(missing_docs)]

use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Deserialize;

use gyrocal::error::{Error, Result};
pub use gyrocal::fit::EARTH_RATE_DPS;

pub mod handheld;
pub mod rig;

/// The whole simulator configuration (TOML). Units are in the names.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// The seed of every random draw: the same seed, the same run.
    pub seed: u64,
    /// Instrument output rate, Hz.
    pub rate_hz: f64,
    /// Host clock at the start of a run, Unix epoch seconds.
    #[serde(default = "default_epoch")]
    pub start_epoch_s: f64,
    /// The gyro's errors.
    pub gyro: GyroConfig,
    /// The accelerometer's errors.
    #[serde(default)]
    pub accel: AccelConfig,
    /// The magnetometer's errors and the field it sees.
    #[serde(default)]
    pub mag: MagConfig,
    /// The turntable's dynamics.
    #[serde(default)]
    pub table: TableConfig,
    /// Where the lab is.
    #[serde(default)]
    pub site: SiteConfig,
    /// The die temperature.
    #[serde(default)]
    pub temperature: TemperatureConfig,
    /// The nominal (datasheet) scale and offset that "before calibration" figures use.
    pub datasheet: Option<Datasheet>,
}

fn default_epoch() -> f64 {
    1_765_630_000.0
}

/// The gyro. Give `matrix` (M, counts per deg/s, row = sensor axis) or `correction_matrix`
/// (eq. (2)'s printed matrix, whose inverse is M: contract section 2).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GyroConfig {
    /// M: counts per deg/s, rows sensor axes.
    pub matrix: Option<[[f64; 3]; 3]>,
    /// M's inverse, as eq. (2) prints it.
    pub correction_matrix: Option<[[f64; 3]; 3]>,
    /// Zero bias w_0 in counts.
    pub bias_counts: [f64; 3],
    /// White rate noise density (angle random walk), deg/s/sqrt(Hz).
    #[serde(default)]
    pub white_dps_rthz: f64,
    /// Steady standard deviation of the Gauss-Markov bias, deg/s.
    #[serde(default)]
    pub gm_sigma_dps: f64,
    /// Correlation time of the Gauss-Markov bias, s.
    #[serde(default = "default_gm_tau")]
    pub gm_tau_s: f64,
    /// Rate random walk, deg/s/sqrt(s).
    #[serde(default)]
    pub rrw_dps_rts: f64,
    /// Round the output to whole counts.
    #[serde(default = "yes")]
    pub quantise: bool,
    /// Saturation, counts (symmetric).
    #[serde(default = "default_range")]
    pub range_counts: f64,
    /// Bias change with temperature, deg/s per deg C away from the reference temperature.
    #[serde(default)]
    pub bias_tempco_dps_per_c: f64,
    /// The bias against the die temperature T as a polynomial about `bias_t_ref_c`: row k
    /// (from 0) holds each axis's coefficient of (T - T_ref)^(k+1), deg/s per (deg C)^(k+1).
    /// The truth that `gyro-fitk thermal` fits (in counts: M times it, contract 8.3).
    #[serde(default)]
    pub bias_poly_dps: Vec<[f64; 3]>,
    /// The reference temperature of `bias_poly_dps`, deg C.
    #[serde(default = "default_t_ref")]
    pub bias_t_ref_c: f64,
}

fn default_t_ref() -> f64 {
    25.0
}

fn default_gm_tau() -> f64 {
    100.0
}
fn yes() -> bool {
    true
}
fn default_range() -> f64 {
    32767.0
}

/// The accelerometer.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelConfig {
    /// Bias in the output unit (g unless `matrix` scales to counts).
    pub bias_g: [f64; 3],
    /// White noise of each sample, g: a noise density of `noise_g sqrt(dt)` g/sqrt(Hz).
    pub noise_g: f64,
    /// The bias's random walk (Kalibr's `accelerometer_random_walk`, in g), g/sqrt(s):
    /// the bias moves by this times sqrt(dt) times a unit normal each sample.
    #[serde(default)]
    pub random_walk_g_rts: f64,
    /// The model `a_raw = A (a + noise) + bias` (rows: accelerometer axes; output units per
    /// g): the identity by default, so that the output is in g. imu_tk's model makes `A`
    /// upper triangular (contract section 8.1).
    #[serde(default = "identity3")]
    pub matrix: [[f64; 3]; 3],
    /// Round the output to whole counts.
    #[serde(default)]
    pub quantise: bool,
    /// The bias against the die temperature T as a polynomial about `bias_t_ref_c`: row k
    /// - 1 holds the coefficients of `(T - t_ref)^k`, g (none by default).
    #[serde(default)]
    pub bias_poly_g: Vec<[f64; 3]>,
    /// The reference temperature of `bias_poly_g`, deg C.
    #[serde(default = "twenty_c")]
    pub bias_t_ref_c: f64,
}

fn twenty_c() -> f64 {
    20.0
}

impl Default for AccelConfig {
    fn default() -> Self {
        AccelConfig {
            bias_g: [0.0; 3],
            noise_g: 0.002,
            random_walk_g_rts: 0.0,
            matrix: identity3(),
            quantise: false,
            bias_poly_g: Vec::new(),
            bias_t_ref_c: 20.0,
        }
    }
}

/// The magnetometer.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagConfig {
    /// Earth's field in ENU, uT (e.g. Chongqing: east ~ -0.3, north ~ 35, up ~ -38).
    pub field_enu_ut: [f64; 3],
    /// Soft iron S (rows: magnetometer axes), `m_raw = S m + hard iron`; the identity by
    /// default.
    #[serde(default = "identity3")]
    pub soft_iron: [[f64; 3]; 3],
    /// The hard-iron offset, uT.
    pub hard_iron_ut: [f64; 3],
    /// White noise of each sample, uT.
    pub noise_ut: f64,
}

fn identity3() -> [[f64; 3]; 3] {
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
}

impl Default for MagConfig {
    fn default() -> Self {
        MagConfig {
            field_enu_ut: [0.0, 35.0, -38.0],
            soft_iron: identity3(),
            hard_iron_ut: [0.0; 3],
            noise_ut: 0.1,
        }
    }
}

/// The turntable's dynamics.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableConfig {
    /// The largest angular acceleration of an axis, deg/s^2.
    pub accel_limit_dps2: f64,
    /// Natural frequency of the rate loop, Hz.
    pub natural_hz: f64,
    /// Damping of the rate loop (below 1 it overshoots).
    pub damping: f64,
    /// Rate ripple, relative to the rate.
    pub ripple_rel: f64,
    /// The ripple's frequency, Hz.
    pub ripple_hz: f64,
    /// STABLE: within this of the command, deg/s, ...
    pub stable_tol_dps: f64,
    /// ... for this long, seconds.
    pub stable_hold_s: f64,
    /// The rate of position moves, deg/s.
    pub slew_dps: f64,
    /// The tolerance of a position for STABLE, degrees.
    pub position_tol_deg: f64,
    /// The error of the table's rate, ppm: it turns at `1 + e` times what it is told (and
    /// reports). Zero by default.
    #[serde(default)]
    pub rate_error_ppm: f64,
    /// The rotation of the table's rate axes from the mount's reference, arcsec, as a
    /// rotation vector in body axes: every table rate reaches the instrument turned by it.
    /// Zero by default.
    #[serde(default)]
    pub misalignment_arcsec: [f64; 3],
}

impl Default for TableConfig {
    fn default() -> Self {
        TableConfig {
            accel_limit_dps2: 200.0,
            natural_hz: 2.0,
            damping: 0.6,
            ripple_rel: 1e-5,
            ripple_hz: 1.3,
            stable_tol_dps: 0.01,
            stable_hold_s: 0.2,
            slew_dps: 30.0,
            position_tol_deg: 0.005,
            rate_error_ppm: 0.0,
            misalignment_arcsec: [0.0; 3],
        }
    }
}

/// Where the lab is.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SiteConfig {
    /// Add Earth's rotation to the body rate.
    pub earth_rate: bool,
    /// The latitude, degrees north.
    pub latitude_deg: f64,
}

/// The die temperature.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemperatureConfig {
    /// The die temperature at the start, deg C (the reference of `bias_tempco_dps_per_c`).
    pub mean_c: f64,
    /// White noise of the reported temperature, deg C.
    pub noise_c: f64,
    /// Linear drift, deg C per hour: a thermal ramp (an oven) when large.
    pub drift_c_per_h: f64,
    /// The reported temperature's step, deg C (0: not quantised). Real sensors give 0.01 to
    /// 0.5 deg C.
    #[serde(default)]
    pub quantum_c: f64,
}

impl Default for TemperatureConfig {
    fn default() -> Self {
        TemperatureConfig {
            mean_c: 25.0,
            noise_c: 0.05,
            drift_c_per_h: 0.0,
            quantum_c: 0.0,
        }
    }
}

/// The nominal conversion a user without a calibration applies: `(counts - offset) / scale`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Datasheet {
    /// Counts per deg/s of each axis.
    pub scale_counts_per_dps: [f64; 3],
    /// Counts at rest of each axis.
    pub offset_counts: [f64; 3],
}

impl SimConfig {
    /// The configuration in the TOML file PATH; every fault is a usage error.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let (place, text) = gyrocal::error::read_named_file(path)?;
        Self::from_toml_str(&text, &place)
    }

    /// The configuration in TEXT; PLACE names it in errors.
    pub fn from_toml_str(text: &str, place: &str) -> Result<Self> {
        let cfg: SimConfig = toml::from_str(text).map_err(|e| {
            Error::usage(
                place,
                format!("not a valid simulator config: {}", e.message()),
            )
        })?;
        cfg.gyro_matrix(place)?;
        if !(cfg.rate_hz.is_finite() && cfg.rate_hz > 0.0) {
            return Err(Error::usage(place, "rate_hz must be positive"));
        }
        Ok(cfg)
    }

    /// M, counts per deg/s (row = sensor axis, column = body axis).
    pub fn gyro_matrix(&self, place: &str) -> Result<Matrix3<f64>> {
        let rows = |m: [[f64; 3]; 3]| Matrix3::from_fn(|r, c| m[r][c]);
        match (self.gyro.matrix, self.gyro.correction_matrix) {
            (Some(m), None) => Ok(rows(m)),
            (None, Some(p)) => rows(p)
                .try_inverse()
                .ok_or_else(|| Error::usage(place, "gyro.correction_matrix is singular")),
            _ => Err(Error::usage(
                place,
                "give exactly one of gyro.matrix and gyro.correction_matrix",
            )),
        }
    }
}

/// One instrument sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Gyro output, counts (whole numbers when quantised).
    pub gyro: [f64; 3],
    /// Accelerometer output, in its unit (g unless its matrix scales to counts).
    pub accel_g: [f64; 3],
    /// Magnetometer output, uT.
    pub mag_ut: [f64; 3],
    /// The reported die temperature, deg C.
    pub temp_c: f64,
}

/// The attitude instrument's error model, with its random state.
#[derive(Debug, Clone)]
pub struct Instrument {
    /// The configuration, less the bias polynomial (in `poly`, so that a sample's copy of the
    /// gyro settings allocates nothing).
    cfg: SimConfig,
    poly: Vec<[f64; 3]>,
    m: Matrix3<f64>,
    rng: ChaCha12Rng,
    gm: Vector3<f64>,
    rrw: Vector3<f64>,
    accel_walk: Vector3<f64>,
    elapsed_s: f64,
}

impl Instrument {
    /// The instrument CFG describes, its random state seeded from it.
    pub fn new(cfg: &SimConfig) -> Result<Self> {
        let m = cfg.gyro_matrix("simulator config")?;
        let mut rng = ChaCha12Rng::seed_from_u64(cfg.seed);
        // Start the Gauss-Markov bias in its steady state, so that a recording is stationary.
        let gm = Vector3::from_fn(|_, _| {
            let n: f64 = StandardNormal.sample(&mut rng);
            cfg.gyro.gm_sigma_dps * n
        });
        let mut cfg = cfg.clone();
        let poly = std::mem::take(&mut cfg.gyro.bias_poly_dps);
        Ok(Instrument {
            cfg,
            poly,
            m,
            rng,
            gm,
            rrw: Vector3::zeros(),
            accel_walk: Vector3::zeros(),
            elapsed_s: 0.0,
        })
    }

    fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    fn normal3(&mut self) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal())
    }

    /// The matrix M in use.
    pub fn matrix(&self) -> Matrix3<f64> {
        self.m
    }

    /// One sample after `dt_s` seconds, for true body rate `w_b_dps` and attitude `c_bn`.
    pub fn sample(&mut self, w_b_dps: Vector3<f64>, c_bn: &Rotation3<f64>, dt_s: f64) -> Sample {
        let g = self.cfg.gyro.clone();
        self.elapsed_s += dt_s;
        // Gauss-Markov: exact discretisation, x' = e^(-dt/tau) x + sigma sqrt(1 - e^(-2dt/tau)) n.
        if g.gm_sigma_dps > 0.0 && g.gm_tau_s > 0.0 {
            let phi = (-dt_s / g.gm_tau_s).exp();
            let kick = g.gm_sigma_dps * (1.0 - phi * phi).sqrt();
            let n = self.normal3();
            self.gm = self.gm * phi + n * kick;
        }
        if g.rrw_dps_rts > 0.0 {
            let n = self.normal3();
            self.rrw += n * (g.rrw_dps_rts * dt_s.sqrt());
        }
        // White noise of density N (deg/s/sqrt(Hz)) sampled at 1/dt: sigma = N / sqrt(dt).
        let white = self.normal3() * (g.white_dps_rthz / dt_s.sqrt());
        let temp = self.cfg.temperature.mean_c
            + self.cfg.temperature.drift_c_per_h * self.elapsed_s / 3600.0;
        let mut tempco =
            Vector3::repeat(g.bias_tempco_dps_per_c * (temp - self.cfg.temperature.mean_c));
        let dt_c = temp - g.bias_t_ref_c;
        let mut power = 1.0;
        for c in &self.poly {
            power *= dt_c;
            tempco += Vector3::from(*c) * power;
        }
        let w = w_b_dps + white + self.gm + self.rrw + tempco;
        let mut out = self.m * w + Vector3::from(g.bias_counts);
        for v in out.iter_mut() {
            if g.quantise {
                *v = v.round();
            }
            *v = v.clamp(-g.range_counts, g.range_counts);
        }
        let up_b = c_bn.transpose() * Vector3::z();
        let mut noise = self.normal3() * self.cfg.accel.noise_g;
        // Drawn only when asked for, so that a recording without it keeps its numbers.
        if self.cfg.accel.random_walk_g_rts > 0.0 {
            let n = self.normal3();
            self.accel_walk += n * (self.cfg.accel.random_walk_g_rts * dt_s.sqrt());
            noise += self.accel_walk;
        }
        let a_m = Matrix3::from_fn(|r, c| self.cfg.accel.matrix[r][c]);
        // In this order, so that the identity gives the same numbers as before it existed.
        let mut a = a_m * up_b + Vector3::from(self.cfg.accel.bias_g) + a_m * noise;
        let mut power = 1.0;
        for c in &self.cfg.accel.bias_poly_g {
            power *= temp - self.cfg.accel.bias_t_ref_c;
            a += Vector3::from(*c) * power;
        }
        if self.cfg.accel.quantise {
            a = a.map(f64::round);
        }
        let soft = Matrix3::from_fn(|r, c| self.cfg.mag.soft_iron[r][c]);
        let m_b = soft * (c_bn.transpose() * Vector3::from(self.cfg.mag.field_enu_ut))
            + Vector3::from(self.cfg.mag.hard_iron_ut)
            + self.normal3() * self.cfg.mag.noise_ut;
        let mut temp_c = temp + self.cfg.temperature.noise_c * self.normal();
        let q = self.cfg.temperature.quantum_c;
        if q > 0.0 {
            temp_c = (temp_c / q).round() * q;
        }
        Sample {
            gyro: [out.x, out.y, out.z],
            accel_g: [a.x, a.y, a.z],
            mag_ut: [m_b.x, m_b.y, m_b.z],
            temp_c,
        }
    }
}

/// What a table axis is told to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Turn at a rate, deg/s.
    Rate(f64),
    /// Move to an angle, degrees, and hold it.
    Position(f64),
    /// Come to rest.
    Stop,
}

/// A table axis's STATUS word.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AxisState {
    /// At rest.
    Stopped,
    /// Changing its rate or position.
    Moving,
    /// Holding its command within tolerance.
    Stable,
    /// Faulted: it stopped and holds no command.
    Fault,
}

impl AxisState {
    /// The state as the wire protocol says it (`STOPPED`, `MOVING`, `STABLE`, `FAULT`).
    pub fn word(self) -> &'static str {
        match self {
            AxisState::Stopped => "STOPPED",
            AxisState::Moving => "MOVING",
            AxisState::Stable => "STABLE",
            AxisState::Fault => "FAULT",
        }
    }
}

/// One table axis: rate loop with acceleration limit, and a position loop on top.
#[derive(Debug, Clone)]
pub struct TableAxis {
    /// Its rate now, deg/s.
    pub rate_dps: f64,
    accel_dps2: f64,
    /// Its angle now, degrees.
    pub angle_deg: f64,
    /// What it was last told.
    pub command: Command,
    in_tol_s: f64,
    /// True once it faulted.
    pub fault: bool,
}

impl Default for TableAxis {
    fn default() -> Self {
        TableAxis {
            rate_dps: 0.0,
            accel_dps2: 0.0,
            angle_deg: 0.0,
            command: Command::Stop,
            in_tol_s: 0.0,
            fault: false,
        }
    }
}

impl TableAxis {
    fn target_rate(&self, cfg: &TableConfig) -> f64 {
        match self.command {
            Command::Rate(r) => r,
            Command::Stop => 0.0,
            Command::Position(target) => {
                // A proportional position loop, limited to the slew rate: 2 /s gain brings the
                // last degree in within about a second.
                (2.0 * (target - self.angle_deg)).clamp(-cfg.slew_dps, cfg.slew_dps)
            }
        }
    }

    /// Advances the axis by `dt_s`; substeps of at most 1 ms keep the loop stable.
    pub fn advance(&mut self, cfg: &TableConfig, dt_s: f64) {
        let n = (dt_s / 1e-3).ceil().max(1.0) as usize;
        let h = dt_s / n as f64;
        let wn = std::f64::consts::TAU * cfg.natural_hz;
        for _ in 0..n {
            let target = self.target_rate(cfg);
            let jerk =
                wn * wn * (target - self.rate_dps) - 2.0 * cfg.damping * wn * self.accel_dps2;
            self.accel_dps2 =
                (self.accel_dps2 + jerk * h).clamp(-cfg.accel_limit_dps2, cfg.accel_limit_dps2);
            self.rate_dps += self.accel_dps2 * h;
            self.angle_deg += self.rate_dps * h;
        }
        let settled = match self.command {
            Command::Position(target) => {
                (target - self.angle_deg).abs() < cfg.position_tol_deg
                    && self.rate_dps.abs() < cfg.stable_tol_dps
            }
            _ => (self.target_rate(cfg) - self.rate_dps).abs() < cfg.stable_tol_dps,
        };
        self.in_tol_s = if settled { self.in_tol_s + dt_s } else { 0.0 };
    }

    /// Its STATUS word under the table's CFG.
    pub fn state(&self, cfg: &TableConfig) -> AxisState {
        if self.fault {
            return AxisState::Fault;
        }
        let held = self.in_tol_s >= cfg.stable_hold_s;
        match self.command {
            Command::Stop | Command::Rate(0.0) if held => AxisState::Stopped,
            _ if held => AxisState::Stable,
            _ => AxisState::Moving,
        }
    }
}

/// The dual-axis table: axis 1 (inner) and axis 2 (outer).
#[derive(Debug, Clone)]
pub struct Table {
    /// Its dynamics.
    pub cfg: TableConfig,
    /// Axis 1 (inner) and axis 2 (outer).
    pub axes: [TableAxis; 2],
    site: SiteConfig,
    t_s: f64,
}

impl Table {
    /// A table at rest with dynamics CFG at SITE.
    pub fn new(cfg: TableConfig, site: SiteConfig) -> Self {
        Table {
            cfg,
            axes: Default::default(),
            site,
            t_s: 0.0,
        }
    }

    /// Tells AXIS (1 or 2) to do C.
    pub fn command(&mut self, axis: u8, c: Command) {
        if let Some(a) = self.axes.get_mut(usize::from(axis).wrapping_sub(1)) {
            a.command = c;
            a.in_tol_s = 0.0;
        }
    }

    /// Tells both axes to come to rest.
    pub fn stop_all(&mut self) {
        for a in &mut self.axes {
            a.command = Command::Stop;
            a.in_tol_s = 0.0;
        }
    }

    /// Moves the table on by DT_S seconds.
    pub fn advance(&mut self, dt_s: f64) {
        for a in &mut self.axes {
            a.advance(&self.cfg, dt_s);
        }
        self.t_s += dt_s;
    }

    /// Rate of an axis including the ripple, deg/s.
    fn rate_with_ripple(&self, i: usize) -> f64 {
        let r = self.axes[i].rate_dps;
        r * (1.0
            + self.cfg.ripple_rel * (std::f64::consts::TAU * self.cfg.ripple_hz * self.t_s).sin())
    }

    /// Body-to-ENU rotation: `Rx(angle2) Rz(angle1)`.
    pub fn attitude(&self) -> Rotation3<f64> {
        let a1 = self.axes[0].angle_deg.to_radians();
        let a2 = self.axes[1].angle_deg.to_radians();
        Rotation3::from_axis_angle(&Vector3::x_axis(), a2)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), a1)
    }

    /// True body rate, deg/s: the table's two rates and (optionally) Earth's.
    pub fn body_rate(&self) -> Vector3<f64> {
        let a1 = self.axes[0].angle_deg.to_radians();
        let axis2_b = Vector3::new(a1.cos(), -a1.sin(), 0.0);
        let mut w = Vector3::z() * self.rate_with_ripple(0) + axis2_b * self.rate_with_ripple(1);
        // The table's own errors, applied only when it has them (so that a table without
        // them gives the same numbers as before they existed).
        if self.cfg.rate_error_ppm != 0.0 {
            w *= 1.0 + self.cfg.rate_error_ppm * 1e-6;
        }
        if self.cfg.misalignment_arcsec != [0.0; 3] {
            let phi = Vector3::from(self.cfg.misalignment_arcsec)
                * (std::f64::consts::PI / 180.0 / 3600.0);
            w = Rotation3::new(phi) * w;
        }
        if self.site.earth_rate {
            let lat = self.site.latitude_deg.to_radians();
            let earth_n = Vector3::new(0.0, lat.cos(), lat.sin()) * EARTH_RATE_DPS;
            w += self.attitude().transpose() * earth_n;
        }
        w
    }

    /// The STATUS word of AXIS (1 or 2).
    pub fn state(&self, axis: u8) -> AxisState {
        self.axes[usize::from(axis) - 1].state(&self.cfg)
    }

    /// The answer to `STATUS <axis>` of the reference protocol.
    pub fn status_line(&self, axis: u8) -> String {
        let a = &self.axes[usize::from(axis) - 1];
        format!(
            "STATUS {axis} {:.4} {:.4} {}",
            a.rate_dps,
            a.angle_deg,
            self.state(axis).word()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> SimConfig {
        SimConfig::from_toml_str(
            r#"
            seed = 3
            rate_hz = 200.0
            [gyro]
            matrix = [[2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, 4.0]]
            bias_counts = [10.0, -20.0, 30.0]
            quantise = false
            "#,
            "t",
        )
        .unwrap()
    }

    #[test]
    fn a_noiseless_instrument_is_the_model() {
        // With no noise terms the output is exactly M w_b + w_0.
        let c = cfg();
        let mut inst = Instrument::new(&c).unwrap();
        let mut c2 = c.clone();
        c2.accel.noise_g = 0.0;
        c2.mag.noise_ut = 0.0;
        c2.temperature.noise_c = 0.0;
        let mut inst2 = Instrument::new(&c2).unwrap();
        let s = inst2.sample(Vector3::new(1.0, 2.0, 3.0), &Rotation3::identity(), 0.005);
        assert_eq!(s.gyro, [12.0, -14.0, 42.0]);
        assert_eq!(s.accel_g, [0.0, 0.0, 1.0]);
        assert_eq!(s.mag_ut, [0.0, 35.0, -38.0]);
        let _ = inst.sample(Vector3::zeros(), &Rotation3::identity(), 0.005);
    }

    #[test]
    fn same_seed_same_samples() {
        let c = cfg();
        let mut a = Instrument::new(&c).unwrap();
        let mut b = Instrument::new(&c).unwrap();
        for _ in 0..100 {
            let w = Vector3::new(0.1, 0.2, 0.3);
            assert_eq!(
                a.sample(w, &Rotation3::identity(), 0.005),
                b.sample(w, &Rotation3::identity(), 0.005)
            );
        }
    }

    #[test]
    fn correction_matrix_is_inverted() {
        let c = SimConfig::from_toml_str(
            "seed = 1\nrate_hz = 100.0\n[gyro]\ncorrection_matrix = [[0.5, 0.0, 0.0], [0.0, 0.25, 0.0], [0.0, 0.0, 2.0]]\nbias_counts = [0.0, 0.0, 0.0]\n",
            "t",
        )
        .unwrap();
        assert_eq!(
            c.gyro_matrix("t").unwrap(),
            Matrix3::from_diagonal(&Vector3::new(2.0, 4.0, 0.5))
        );
    }

    #[test]
    fn geometry_presents_each_body_axis() {
        let mut t = Table::new(TableConfig::default(), SiteConfig::default());
        // Inner axis turning: body z.
        t.axes[0].rate_dps = 10.0;
        assert!((t.body_rate() - Vector3::new(0.0, 0.0, 10.0)).norm() < 1e-12);
        // Outer axis with the inner at 0: body x; at -90 deg: body y.
        t.axes[0].rate_dps = 0.0;
        t.axes[1].rate_dps = 10.0;
        assert!((t.body_rate() - Vector3::new(10.0, 0.0, 0.0)).norm() < 1e-9);
        t.axes[0].angle_deg = -90.0;
        assert!((t.body_rate() - Vector3::new(0.0, 10.0, 0.0)).norm() < 1e-9);
        // Level, x east, y north at zero angles.
        t.axes[0].angle_deg = 0.0;
        assert!((t.attitude().matrix() - Matrix3::identity()).norm() < 1e-15);
    }

    #[test]
    fn a_rate_step_overshoots_settles_and_reports_stable() {
        let mut t = Table::new(TableConfig::default(), SiteConfig::default());
        t.command(1, Command::Rate(100.0));
        let mut peak: f64 = 0.0;
        let mut stable_at = None;
        for k in 0..2000 {
            t.advance(0.005);
            peak = peak.max(t.axes[0].rate_dps);
            if stable_at.is_none() && t.state(1) == AxisState::Stable {
                stable_at = Some(k as f64 * 0.005);
            }
        }
        // Damping 0.6 overshoots; the acceleration limit (200 deg/s^2) makes the ramp take
        // at least 0.5 s.
        assert!(peak > 100.5 && peak < 115.0, "peak {peak}");
        let at = stable_at.expect("becomes stable");
        assert!(at > 0.5 && at < 5.0, "stable after {at} s");
        assert!((t.axes[0].rate_dps - 100.0).abs() < 0.01);
        t.stop_all();
        for _ in 0..2000 {
            t.advance(0.005);
        }
        assert_eq!(t.state(1), AxisState::Stopped);
    }

    #[test]
    fn position_moves_arrive_and_hold() {
        let mut t = Table::new(TableConfig::default(), SiteConfig::default());
        t.command(1, Command::Position(-90.0));
        for _ in 0..4000 {
            t.advance(0.005);
        }
        assert!(
            (t.axes[0].angle_deg + 90.0).abs() < 0.005,
            "{}",
            t.axes[0].angle_deg
        );
        assert_eq!(t.state(1), AxisState::Stable);
        assert!(t.status_line(1).starts_with("STATUS 1 "));
    }

    #[test]
    fn earth_rate_is_seen_at_rest() {
        let site = SiteConfig {
            earth_rate: true,
            latitude_deg: 30.0,
        };
        let t = Table::new(TableConfig::default(), site);
        let w = t.body_rate();
        assert!((w.norm() - EARTH_RATE_DPS).abs() < 1e-15);
        assert!((w.z - EARTH_RATE_DPS * 0.5).abs() < 1e-15);
    }
}
