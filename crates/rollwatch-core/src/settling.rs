//! Settling: when the IMU's attitude may be believed. An accelerometer sample of a
//! tractor whose engine runs is off by degrees (white noise and vibration); the first
//! attitude must come from many of them, and be published only once their scatter shows
//! it is within the bound. Two statistics, both plain types fed with samples:
//!
//! - [`StandingWindow`]: standing still, the mean of the accelerometer is gravity and the
//!   mean of the gyro is its bias. The mean's uncertainty comes from the scatter of block
//!   means (the method of batch means: blocks of [`BLOCK_NS`] of the accelerometer after
//!   the estimator's two-pole low-pass, so engine vibration hardly reaches a block mean),
//!   widened by Student's t for the few blocks there are and by
//!   [`CORRELATION_SD_FACTOR`] for the low-pass's memory across a block boundary.
//! - [`AgreementWindow`]: started on the move, the filter's attitude is believed once the
//!   accelerometer (kinematics removed) agrees with it: the mean disagreement over the
//!   last blocks plus its confidence interval within the bound. A gyro bias not yet
//!   learned shows here as a steady disagreement (bias / gain), so it holds SETTLING.
//!
//! The bound is 99 % confidence on the tilt: per axis of the horizontal plane the larger
//! variance, radially 3.035 σ (P(R > 3.035 σ) = 1 % for a two-axis Gaussian), scaled by
//! t(ν)/z for ν + 1 blocks. No allocation: fixed arrays.

#[cfg(not(any(test, feature = "std")))]
use crate::math::Float as _;

use nalgebra::{Matrix3, Vector3};

/// Length of one block, ns: two periods of a 14 Hz vibration, which the low-pass has
/// already taken down 13×; short, so that Student's t for the few blocks of the first
/// second costs little.
pub const BLOCK_NS: i64 = 150_000_000;
/// Blocks of disagreement the moving rule judges (9.6 s: on the move a block's
/// disagreement scatters by about half a degree — the low-passed accelerometer, the
/// speed's derivative — so a bound of 0.5° needs tens of blocks).
pub const AGREEMENT_BLOCKS: usize = 64;
/// Adjacent block means of the low-passed accelerometer (two poles of τ = 40 ms, blocks
/// of 150 ms) are correlated by ρ ≈ 0.4 τ / T ≈ 0.11: the scatter understates the mean's
/// deviation by about √(1 + 2ρ) ≈ 1.10.
pub const CORRELATION_SD_FACTOR: f64 = 1.1;
/// A gap longer than this between accelerometer samples breaks a window.
const MAX_GAP_NS: i64 = 100_000_000;

/// Two-sided 99.5 % quantiles of Student's t for ν = 1..30 degrees of freedom.
const T_995: [f64; 30] = [
    63.657, 9.925, 5.841, 4.604, 4.032, 3.707, 3.499, 3.355, 3.250, 3.169, 3.106, 3.055, 3.012,
    2.977, 2.947, 2.921, 2.898, 2.878, 2.861, 2.845, 2.831, 2.819, 2.807, 2.797, 2.787, 2.779,
    2.771, 2.763, 2.756, 2.750,
];
const Z_995: f64 = 2.5758;
/// The radial 99 % factor of a two-axis Gaussian: √(−2 ln 0.01).
const RADIAL_99: f64 = 3.0349;

/// The confidence factor on a mean of `n` block means (∞ for fewer than two).
pub fn confidence_factor(n: u32) -> f64 {
    let nu = n.saturating_sub(1);
    let t = match nu {
        0 => return f64::INFINITY,
        1..=30 => T_995[nu as usize - 1],
        _ => {
            // Cornish–Fisher expansion of t in 1/ν (within 0.001 of the table at ν = 30).
            let (z, v) = (Z_995, f64::from(nu));
            z + (z * z * z + z) / (4.0 * v)
                + (5.0 * z.powi(5) + 16.0 * z * z * z + 3.0 * z) / (96.0 * v * v)
        }
    };
    RADIAL_99 * t / Z_995
}

/// The larger variance of `cov` in the plane orthogonal to the unit vector `u`.
fn largest_across(cov: &Matrix3<f64>, u: &Vector3<f64>) -> f64 {
    // An orthonormal basis (e1, e2) of the plane.
    let a = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = u.cross(&a).normalize();
    let e2 = u.cross(&e1);
    let (p, q, r) = (
        e1.dot(&(cov * e1)),
        e2.dot(&(cov * e2)),
        e1.dot(&(cov * e2)),
    );
    let h = 0.5 * (p + q);
    h + (0.25 * (p - q) * (p - q) + r * r).max(0.0).sqrt()
}

/// Running mean and covariance of block means (Welford).
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
struct BlockStats {
    n: u32,
    mean: Vector3<f64>,
    m2: Matrix3<f64>,
}

impl BlockStats {
    const EMPTY: BlockStats = BlockStats {
        n: 0,
        mean: Vector3::new(0.0, 0.0, 0.0),
        m2: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    fn push(&mut self, x: &Vector3<f64>) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / f64::from(self.n);
        self.m2 += d * (x - self.mean).transpose();
    }

    /// Covariance of the mean of the blocks (the sample covariance over n).
    fn cov_of_mean(&self) -> Matrix3<f64> {
        if self.n < 2 {
            return Matrix3::from_diagonal_element(f64::INFINITY);
        }
        let n = f64::from(self.n);
        self.m2 / ((n - 1.0) * n)
    }
}

/// A block being filled: sums of one quantity's samples since `start_ns`.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
struct Block {
    start_ns: i64,
    sum: Vector3<f64>,
    n: u32,
}

impl Block {
    fn new(start_ns: i64) -> Block {
        Block {
            start_ns,
            sum: Vector3::zeros(),
            n: 0,
        }
    }

    /// Adds `x` at `t_ns`; the mean of the block it closes, if this sample starts a new one.
    fn push(&mut self, t_ns: i64, x: &Vector3<f64>) -> Option<Vector3<f64>> {
        let closed = (t_ns.saturating_sub(self.start_ns) >= BLOCK_NS && self.n > 0).then(|| {
            let m = self.sum / f64::from(self.n);
            *self = Block::new(t_ns);
            m
        });
        self.sum += x;
        self.n += 1;
        closed
    }
}

/// Samples cut into blocks of [`BLOCK_NS`]; a gap longer than [`MAX_GAP_NS`] (or time
/// going back) starts afresh.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
struct Blocker {
    block: Option<Block>,
    last_t_ns: Option<i64>,
}

impl Blocker {
    const fn new() -> Blocker {
        Blocker {
            block: None,
            last_t_ns: None,
        }
    }

    /// One sample: whether what came before is to be forgotten (a gap), and the mean of
    /// the block this sample closed.
    fn push(&mut self, t_ns: i64, x: &Vector3<f64>) -> (bool, Option<Vector3<f64>>) {
        let gap = self
            .last_t_ns
            .is_some_and(|t0| t_ns.saturating_sub(t0) > MAX_GAP_NS || t_ns < t0);
        if gap {
            self.block = None;
        }
        self.last_t_ns = Some(t_ns);
        let block = self.block.get_or_insert_with(|| Block::new(t_ns));
        (gap, block.push(t_ns, x))
    }

    /// Whether a block is being filled.
    fn started(&self) -> bool {
        self.block.is_some()
    }
}

/// The accelerometer and gyro of a tractor standing still.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct StandingWindow {
    blocks: Blocker,
    accel: BlockStats,
    /// The bound as the last block and the one before it closed: the window settles on
    /// the larger (a bound that dips for one block, the scatter low by chance, is not
    /// taken: the first dip is what a stop at the first crossing would take).
    bounds_rad: [f64; 2],
    gyro_sum: Vector3<f64>,
    gyro_n: u32,
}

impl Default for StandingWindow {
    fn default() -> Self {
        StandingWindow::new()
    }
}

impl StandingWindow {
    pub const fn new() -> StandingWindow {
        StandingWindow {
            blocks: Blocker::new(),
            accel: BlockStats::EMPTY,
            bounds_rad: [f64::INFINITY; 2],
            gyro_sum: Vector3::new(0.0, 0.0, 0.0),
            gyro_n: 0,
        }
    }

    /// Forgets every sample (the tractor moved, a sensor was away).
    pub fn reset(&mut self) {
        *self = StandingWindow::new();
    }

    /// An accelerometer sample (body frame, m/s²). A gap in the samples starts afresh.
    pub fn push_accel(&mut self, t_ns: i64, f: &Vector3<f64>) {
        let (gap, closed) = self.blocks.push(t_ns, f);
        if gap {
            let blocks = self.blocks;
            self.reset();
            self.blocks = blocks;
        }
        if let Some(m) = closed {
            self.accel.push(&m);
            self.bounds_rad = [self.bounds_rad[1], self.block_bound_rad()];
        }
    }

    /// A gyro sample (body frame, rad/s, uncorrected): its mean is the bias.
    pub fn push_gyro(&mut self, w: &Vector3<f64>) {
        if self.blocks.started() {
            self.gyro_sum += w;
            self.gyro_n += 1;
        }
    }

    /// Complete blocks so far.
    pub fn blocks(&self) -> u32 {
        self.accel.n
    }

    /// The mean of the complete blocks (gravity, body frame, m/s²); zero before one.
    pub fn mean_accel(&self) -> Vector3<f64> {
        self.accel.mean
    }

    /// The mean gyro reading (its bias, rad/s).
    pub fn gyro_mean(&self) -> Option<Vector3<f64>> {
        (self.gyro_n > 0).then(|| self.gyro_sum / f64::from(self.gyro_n))
    }

    /// The 99 % bound on the tilt of the mean's direction (rad), the larger of the last
    /// two blocks'; ∞ before three blocks.
    pub fn tilt_bound_rad(&self) -> f64 {
        self.bounds_rad[0].max(self.bounds_rad[1])
    }

    /// The bound with the blocks so far.
    fn block_bound_rad(&self) -> f64 {
        let g = self.accel.mean.norm();
        if self.accel.n < 2 || g <= 0.0 {
            return f64::INFINITY;
        }
        let u = self.accel.mean / g;
        let var = largest_across(&self.accel.cov_of_mean(), &u);
        confidence_factor(self.accel.n) * CORRELATION_SD_FACTOR * var.sqrt() / g
    }
}

/// The disagreement between the filter's attitude and the accelerometer, in blocks.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct AgreementWindow {
    blocks: Blocker,
    #[serde(with = "crate::fixed_array")]
    ring: [Vector3<f64>; AGREEMENT_BLOCKS],
    /// Blocks written (the ring holds the last `AGREEMENT_BLOCKS`).
    written: usize,
}

impl Default for AgreementWindow {
    fn default() -> Self {
        AgreementWindow::new()
    }
}

impl AgreementWindow {
    /// Its count cannot overflow (a restored snapshot is checked).
    pub fn is_consistent(&self) -> bool {
        self.written < usize::MAX / 2
    }

    pub const fn new() -> AgreementWindow {
        AgreementWindow {
            blocks: Blocker::new(),
            ring: [Vector3::new(0.0, 0.0, 0.0); AGREEMENT_BLOCKS],
            written: 0,
        }
    }

    pub fn reset(&mut self) {
        *self = AgreementWindow::new();
    }

    /// One disagreement: the rotation (body frame, rad) from the measured up to the
    /// estimated up, at `t_ns`.
    pub fn push(&mut self, t_ns: i64, e: &Vector3<f64>) {
        let (gap, closed) = self.blocks.push(t_ns, e);
        if gap {
            self.written = 0;
        }
        if let Some(m) = closed {
            self.ring[self.written % AGREEMENT_BLOCKS] = m;
            self.written += 1;
        }
    }

    /// The 99 % bound on the attitude's error (rad): the mean disagreement over the last
    /// [`AGREEMENT_BLOCKS`] blocks plus its confidence interval; ∞ until the ring is full.
    /// `up`: the body's up (the disagreement, a rotation, lies across it).
    pub fn error_bound_rad(&self, up: &Vector3<f64>) -> f64 {
        if self.written < AGREEMENT_BLOCKS || up.norm() <= 0.0 {
            return f64::INFINITY;
        }
        // The scatter from every block; the mean over all of them and over the newest
        // half: the error may still be moving (the filter learning its gyro bias on the
        // move swings it with a period of tens of seconds), so both must be within.
        let mut all = BlockStats::EMPTY;
        let mut newest = Vector3::zeros();
        let half = AGREEMENT_BLOCKS / 2;
        for k in 0..AGREEMENT_BLOCKS {
            let m = &self.ring[(self.written + k) % AGREEMENT_BLOCKS];
            all.push(m);
            if k >= half {
                newest += m / half as f64;
            }
        }
        let n = AGREEMENT_BLOCKS as f64;
        let block_var = largest_across(&all.cov_of_mean(), &up.normalize()) * n;
        let within = |mean: &Vector3<f64>, blocks: usize| {
            mean.norm()
                + confidence_factor(blocks as u32)
                    * CORRELATION_SD_FACTOR
                    * (block_var / blocks as f64).sqrt()
        };
        within(&all.mean, AGREEMENT_BLOCKS).max(within(&newest, half))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_confidence_factor_falls_with_the_blocks_to_the_radial_99_percent() {
        assert!(confidence_factor(1).is_infinite());
        assert!((confidence_factor(2) - 3.0349 * 63.657 / 2.5758).abs() < 1e-9);
        let k31 = confidence_factor(31);
        assert!((k31 - 3.0349 * 2.750 / 2.5758).abs() < 0.003, "{k31}");
        assert!(confidence_factor(1000) > RADIAL_99 && confidence_factor(1000) < 3.05);
        for n in 2..200 {
            assert!(confidence_factor(n + 1) < confidence_factor(n));
        }
    }

    #[test]
    fn a_quiet_standing_window_settles_in_three_blocks_and_says_the_mean() {
        let mut w = StandingWindow::new();
        let f = Vector3::new(1.0, -2.0, 9.5);
        let mut t = 0;
        while w.blocks() < 2 {
            w.push_accel(t, &f);
            t += 10_000_000;
        }
        assert!(w.tilt_bound_rad().is_infinite(), "one bound only");
        while w.blocks() < 3 {
            w.push_accel(t, &f);
            w.push_gyro(&Vector3::new(0.01, 0.0, -0.02));
            t += 10_000_000;
        }
        assert!(t <= 3 * BLOCK_NS + 20_000_000, "{t}");
        assert!(w.tilt_bound_rad() < 1e-9);
        assert!((w.mean_accel() - f).norm() < 1e-12);
        assert!((w.gyro_mean().unwrap() - Vector3::new(0.01, 0.0, -0.02)).norm() < 1e-12);
        // A gap starts afresh.
        w.push_accel(t + 500_000_000, &f);
        assert_eq!(w.blocks(), 0);
        assert!(w.tilt_bound_rad().is_infinite());
    }

    #[test]
    fn the_agreement_window_fills_its_ring_and_a_gap_or_time_going_back_empties_it() {
        let mut w = AgreementWindow::new();
        let up = Vector3::new(0.0, 0.0, 1.0);
        let e = Vector3::new(0.001, 0.0, 0.0);
        let mut t = 0;
        let fill = |w: &mut AgreementWindow, t: &mut i64| {
            while w.error_bound_rad(&up).is_infinite() {
                w.push(*t, &e);
                *t += 10_000_000;
                assert!(*t < 20_000_000_000, "the ring never filled");
            }
        };
        fill(&mut w, &mut t);
        assert!((w.error_bound_rad(&up) - 0.001).abs() < 1e-9);
        w.push(t + MAX_GAP_NS + 1, &e);
        assert!(w.error_bound_rad(&up).is_infinite(), "a gap starts afresh");
        t += MAX_GAP_NS + 1;
        fill(&mut w, &mut t);
        w.push(t - 1_000_000_000, &e);
        assert!(
            w.error_bound_rad(&up).is_infinite(),
            "time going back starts afresh"
        );
        // The extremes of a timestamp neither overflow nor settle.
        w.push(i64::MIN, &e);
        w.push(i64::MAX, &e);
        assert!(w.error_bound_rad(&up).is_infinite());
    }
}
