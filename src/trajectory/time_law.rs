//! The quintic time law of seed 001, Section 3.4: s(t) from 0 to L with zero velocity and
//! acceleration at both ends, so that velocity and acceleration are continuous where segments
//! meet.
//!
//! s(t) = L σ(t/T), σ(τ) = 10τ³ − 15τ⁴ + 6τ⁵. The peaks are max σ' = 15/8 (at τ = 1/2) and
//! max |σ''| = 10/√3 (at τ = 1/2 ∓ √3/6), so the peak velocity is 15L/(8T) and the peak
//! acceleration 10L/(√3 T²), and the shortest duration under limits v_max, a_max is
//! T = max(15L/(8 v_max), sqrt(10L/(√3 a_max))).

use super::{invalid, TrajectoryError};

/// max over τ of dσ/dτ.
pub const QUINTIC_PEAK_VELOCITY: f64 = 15.0 / 8.0;
/// max over τ of |d²σ/dτ²| = 10/√3.
pub const QUINTIC_PEAK_ACCELERATION: f64 = 5.773_502_691_896_258;

/// σ(τ), dσ/dτ, d²σ/dτ² of the normalised quintic; τ outside [0, 1] is at rest at 0 or 1.
#[inline]
pub fn quintic_normalised(tau: f64) -> (f64, f64, f64) {
    if tau <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    if tau >= 1.0 {
        return (1.0, 0.0, 0.0);
    }
    let t2 = tau * tau;
    let t3 = t2 * tau;
    let u = 1.0 - tau;
    let s = t3 * (10.0 + tau * (-15.0 + 6.0 * tau));
    let ds = 30.0 * t2 * u * u;
    let dds = 60.0 * tau * u * (1.0 - 2.0 * tau);
    (s, ds, dds)
}

fn check_length(what: &str, length: f64) -> Result<(), TrajectoryError> {
    if !(length.is_finite() && length >= 0.0) {
        return Err(invalid(
            what,
            format!("length must be a finite number >= 0, got {length}"),
        ));
    }
    Ok(())
}

fn check_positive(what: &str, name: &str, v: f64) -> Result<(), TrajectoryError> {
    if !(v.is_finite() && v > 0.0) {
        return Err(invalid(
            what,
            format!("{name} must be a positive finite number, got {v}"),
        ));
    }
    Ok(())
}

/// s(t) = L σ(t/T) on [0, T].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct QuinticTimeLaw {
    /// L (m or rad).
    pub length: f64,
    /// T (s); 0 only for L = 0.
    pub duration: f64,
}

impl QuinticTimeLaw {
    /// A law of length L over duration T (T > 0, or T = 0 with L = 0).
    pub fn new(length: f64, duration: f64) -> Result<QuinticTimeLaw, TrajectoryError> {
        check_length("quintic time law", length)?;
        if !(duration.is_finite() && duration >= 0.0) || (duration == 0.0 && length > 0.0) {
            return Err(invalid(
                "quintic time law",
                format!("duration must be finite and > 0 for length {length}, got {duration}"),
            ));
        }
        Ok(QuinticTimeLaw { length, duration })
    }

    /// The shortest duration with peak velocity <= v_max and peak acceleration <= a_max.
    pub fn min_duration(length: f64, v_max: f64, a_max: f64) -> Result<f64, TrajectoryError> {
        check_length("quintic time law", length)?;
        check_positive("quintic time law", "velocity limit", v_max)?;
        check_positive("quintic time law", "acceleration limit", a_max)?;
        Ok(min_duration_unchecked(length, v_max, a_max))
    }

    /// The shortest law of length L under the limits.
    pub fn from_limits(
        length: f64,
        v_max: f64,
        a_max: f64,
    ) -> Result<QuinticTimeLaw, TrajectoryError> {
        let duration = Self::min_duration(length, v_max, a_max)?;
        Ok(QuinticTimeLaw { length, duration })
    }

    /// (σ, dσ/dt, d²σ/dt²) of the normalised law at time t.
    #[inline]
    pub fn normalised(&self, t: f64) -> (f64, f64, f64) {
        if self.duration <= 0.0 {
            return (1.0, 0.0, 0.0);
        }
        let inv = 1.0 / self.duration;
        let (s, ds, dds) = quintic_normalised(t * inv);
        (s, ds * inv, dds * inv * inv)
    }

    /// (s, ṡ, s̈) at time t.
    #[inline]
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let (s, ds, dds) = self.normalised(t);
        (self.length * s, self.length * ds, self.length * dds)
    }

    /// 15 L / (8 T).
    pub fn peak_velocity(&self) -> f64 {
        if self.duration <= 0.0 {
            0.0
        } else {
            QUINTIC_PEAK_VELOCITY * self.length / self.duration
        }
    }

    /// 10 L / (√3 T²).
    pub fn peak_acceleration(&self) -> f64 {
        if self.duration <= 0.0 {
            0.0
        } else {
            QUINTIC_PEAK_ACCELERATION * self.length / (self.duration * self.duration)
        }
    }
}

/// T = max(15L/(8 v), sqrt(10L/(√3 a))); inputs already checked.
#[inline]
pub(crate) fn min_duration_unchecked(length: f64, v_max: f64, a_max: f64) -> f64 {
    if length <= 0.0 {
        return 0.0;
    }
    (QUINTIC_PEAK_VELOCITY * length / v_max)
        .max((QUINTIC_PEAK_ACCELERATION * length / a_max).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_constants_match_their_closed_forms() {
        assert!((QUINTIC_PEAK_ACCELERATION - 10.0 / 3f64.sqrt()).abs() < 1e-15);
        let (_, ds, _) = quintic_normalised(0.5);
        assert!((ds - QUINTIC_PEAK_VELOCITY).abs() < 1e-15);
        let (_, _, dds) = quintic_normalised(0.5 - 3f64.sqrt() / 6.0);
        assert!((dds - QUINTIC_PEAK_ACCELERATION).abs() < 1e-12);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(QuinticTimeLaw::min_duration(-1.0, 1.0, 1.0).is_err());
        assert!(QuinticTimeLaw::min_duration(1.0, 0.0, 1.0).is_err());
        assert!(QuinticTimeLaw::min_duration(1.0, 1.0, f64::INFINITY).is_err());
        assert!(QuinticTimeLaw::min_duration(f64::NAN, 1.0, 1.0).is_err());
        assert!(QuinticTimeLaw::new(1.0, 0.0).is_err());
        assert!(QuinticTimeLaw::new(0.0, 0.0).is_ok());
        assert_eq!(QuinticTimeLaw::min_duration(0.0, 1.0, 1.0).unwrap(), 0.0);
    }
}
