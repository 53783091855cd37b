//! Estimators on synthetic data with known truth: bias, white noise, i16 quantisation, accelerations.

use hw_bridge::calibration::{CalibrationConfig, CalibrationProgress, GyroBiasCalibrator};
use hw_bridge::complementary::{ComplementaryConfig, ComplementaryFilter};
use hw_bridge::estimator::tilt_from_accel_rad;
use hw_bridge::kalman::{KalmanConfig, TiltKalmanFilter};
use hw_bridge::odometry::{OdometryConfig, WheelOdometry};
use hw_bridge::units::{ImuSampleSi, ImuScale};
use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

const G: f64 = 9.81;
const DT_S: f64 = 0.001;
const GYRO_BIAS_RAD_S: f64 = 0.05;
const GYRO_NOISE_RAD_S: f64 = 0.003;
const ACCEL_NOISE_M_S2: f64 = 0.08;

struct Noise(Pcg64Mcg);

impl Noise {
    fn normal(&mut self) -> f64 {
        let u1 = 1.0 - (self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        let u2 = (self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// The IMU at the axle (height 0) of a body at tilt `θ`, rate `θ̇`, axle acceleration `ẍ`:
/// `a = (cos θ·ẍ − sin θ·g, 0, sin θ·ẍ + cos θ·g)`, gyro `(0, θ̇, 0)`, plus bias and noise,
/// quantised to i16 at the default ranges and converted back, as the bridge would see it.
fn measure(noise: &mut Noise, tilt: f64, rate: f64, xdd: f64) -> ImuSampleSi {
    let (s, c) = tilt.sin_cos();
    let truth = ImuSampleSi {
        accel_m_s2: [
            c * xdd - s * G + ACCEL_NOISE_M_S2 * noise.normal(),
            ACCEL_NOISE_M_S2 * noise.normal(),
            s * xdd + c * G + ACCEL_NOISE_M_S2 * noise.normal(),
        ],
        gyro_rad_s: [
            GYRO_NOISE_RAD_S * noise.normal(),
            rate + GYRO_BIAS_RAD_S + GYRO_NOISE_RAD_S * noise.normal(),
            GYRO_NOISE_RAD_S * noise.normal(),
        ],
    };
    let scale = ImuScale::default();
    let (a, g) = scale.quantise(&truth);
    scale.to_si(a, g)
}

/// Tilt 0.1·sin(2π·0.5·t) rad while the axle accelerates at 2·sin(2π·2·t) m/s².
fn trajectory(t: f64) -> (f64, f64, f64) {
    let w = std::f64::consts::TAU * 0.5;
    let wx = std::f64::consts::TAU * 2.0;
    (
        0.1 * (w * t).sin(),
        0.1 * w * (w * t).cos(),
        2.0 * (wx * t).sin(),
    )
}

fn calibrate(noise: &mut Noise) -> hw_bridge::calibration::Calibration {
    let mut cal = GyroBiasCalibrator::new(CalibrationConfig::default());
    loop {
        if let CalibrationProgress::Done(c) = cal.push(&measure(noise, 0.0, 0.0, 0.0)) {
            return c;
        }
    }
}

#[test]
fn calibration_finds_the_bias() {
    let mut noise = Noise(Pcg64Mcg::seed_from_u64(1));
    let c = calibrate(&mut noise);
    // 500 samples of σ = 0.003 rad/s: the mean is within 3σ/√500 = 4e-4 rad/s, plus half an LSB
    assert!(
        (c.gyro_bias_rad_s[1] - GYRO_BIAS_RAD_S).abs() < 7e-4,
        "{c:?}"
    );
    assert!(c.gyro_bias_rad_s[0].abs() < 7e-4 && c.gyro_bias_rad_s[2].abs() < 7e-4);
    assert!(c.initial_tilt_rad.abs() < 0.002);
    assert!((c.gyro_noise_std_rad_s[1] - GYRO_NOISE_RAD_S).abs() < 5e-4);
}

#[test]
fn calibration_restarts_when_the_robot_moves() {
    let mut noise = Noise(Pcg64Mcg::seed_from_u64(2));
    let mut cal = GyroBiasCalibrator::new(CalibrationConfig::default());
    for _ in 0..100 {
        cal.push(&measure(&mut noise, 0.0, 0.0, 0.0));
    }
    let moved = cal.push(&measure(&mut noise, 0.0, 1.0, 0.0));
    assert!(
        matches!(moved, CalibrationProgress::Restarted(_)),
        "{moved:?}"
    );
    // a slow wobble within the rate limit is caught by the scatter check at the end
    let mut last = None;
    for i in 0..500 {
        let rate = 0.1 * (i as f64 * 0.05).sin();
        last = Some(cal.push(&measure(&mut noise, 0.0, rate, 0.0)));
    }
    assert!(
        matches!(last, Some(CalibrationProgress::Restarted(_))),
        "{last:?}"
    );
}

struct Errors {
    kalman_rms: f64,
    complementary_rms: f64,
    accel_rms: f64,
    kalman_bias: f64,
}

fn run_filters(seed: u64, duration_s: f64) -> Errors {
    let mut noise = Noise(Pcg64Mcg::seed_from_u64(seed));
    let cal = calibrate(&mut noise);
    let (tilt0, _, _) = trajectory(0.0);
    let mut kalman = TiltKalmanFilter::new(KalmanConfig::default(), tilt0, cal.gyro_bias_rad_s[1]);
    let mut comp = ComplementaryFilter::new(
        ComplementaryConfig::default(),
        tilt0,
        cal.gyro_bias_rad_s[1],
    );
    let (mut ek, mut ec, mut ea, mut n) = (0.0, 0.0, 0.0, 0usize);
    let steps = (duration_s / DT_S) as usize;
    for i in 1..=steps {
        let t = i as f64 * DT_S;
        let (tilt, rate, xdd) = trajectory(t);
        let sample = measure(&mut noise, tilt, rate, xdd);
        let k = kalman.update(&sample, DT_S);
        let c = comp.update(&sample, DT_S);
        if t > 2.0 {
            ek += (k.tilt_rad - tilt).powi(2);
            ec += (c.tilt_rad - tilt).powi(2);
            ea += (tilt_from_accel_rad(sample.accel_m_s2) - tilt).powi(2);
            n += 1;
        }
    }
    let rms = |s: f64| (s / n as f64).sqrt();
    Errors {
        kalman_rms: rms(ek),
        complementary_rms: rms(ec),
        accel_rms: rms(ea),
        kalman_bias: kalman.estimate().gyro_bias_rad_s,
    }
}

#[test]
fn filters_track_tilt_through_accelerations() {
    for seed in [3, 4, 5] {
        let e = run_filters(seed, 20.0);
        eprintln!(
            "seed {seed}: tilt RMS error kalman {:.5} rad, complementary {:.5} rad, raw accel {:.5} rad; kalman bias {:.5} rad/s",
            e.kalman_rms, e.complementary_rms, e.accel_rms, e.kalman_bias
        );
        // raw accelerometer tilt is off by ẍ/g: 2/9.81 = 0.2 rad peak, 0.14 rad RMS
        assert!(e.accel_rms > 0.1);
        // the gyro carries the tilt; what remains is the accelerometer leaking through the
        // filters' low-pass (2 Hz acceleration, 0.5 s or ~2 s time constants): < 10 mrad
        assert!(e.kalman_rms < 0.01, "kalman {}", e.kalman_rms);
        assert!(
            e.complementary_rms < 0.03,
            "complementary {}",
            e.complementary_rms
        );
        assert!(e.kalman_rms * 10.0 < e.accel_rms);
        assert!((e.kalman_bias - GYRO_BIAS_RAD_S).abs() < 0.003);
    }
}

#[test]
fn kalman_learns_an_uncalibrated_bias() {
    let mut noise = Noise(Pcg64Mcg::seed_from_u64(6));
    let config = KalmanConfig {
        initial_bias_std_rad_s: 0.1,
        ..KalmanConfig::default()
    };
    // starts believing the bias is zero; the truth is 0.05 rad/s
    let mut kalman = TiltKalmanFilter::new(config, 0.0, 0.0);
    let mut worst_late_error = 0.0f64;
    for i in 1..=30_000 {
        let t = i as f64 * DT_S;
        let (tilt, rate, _) = trajectory(t);
        let est = kalman.update(&measure(&mut noise, tilt, rate, 0.0), DT_S);
        if t > 20.0 {
            worst_late_error = worst_late_error.max((est.tilt_rad - tilt).abs());
        }
    }
    let bias = kalman.estimate().gyro_bias_rad_s;
    eprintln!(
        "learned bias {bias:.5} rad/s, worst tilt error after 20 s {worst_late_error:.5} rad"
    );
    assert!((bias - GYRO_BIAS_RAD_S).abs() < 0.003, "bias {bias}");
    assert!(worst_late_error < 0.02);
}

#[test]
fn odometry_recovers_position_and_velocity() {
    let config = OdometryConfig::default();
    let enc = config.encoder;
    let mut odo = WheelOdometry::new(config);
    let v = 0.3;
    let tilt = 0.05;
    let mut last = Default::default();
    for i in 0..3000 {
        let t = i as f64 * DT_S;
        let x = v * t + enc.wheel_radius_m * tilt;
        // encoders count the wheel relative to the body: x/r − θ
        let counts = ((x / enc.wheel_radius_m - tilt) * enc.counts_per_revolution
            / std::f64::consts::TAU)
            .floor() as i32;
        last = odo.update(t, counts, counts, tilt, 0.0);
        if i > 500 {
            assert!((last.position_m - x).abs() < 2.0 * enc.m_per_count());
        }
    }
    assert!((last.velocity_m_s - v).abs() < 0.02, "{last:?}");
}

#[test]
fn odometry_survives_counter_wrap() {
    let mut odo = WheelOdometry::new(OdometryConfig::default());
    odo.update(0.0, i32::MAX - 5, i32::MAX - 5, 0.0, 0.0);
    let est = odo.update(0.001, i32::MIN + 4, i32::MIN + 4, 0.0, 0.0);
    let expected = OdometryConfig::default().encoder.counts_to_m(10);
    assert!((est.position_m - expected).abs() < 1e-12);
}
