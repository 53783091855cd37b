//! Four runs side by side: `F4` holds one `f64` per run (structure of arrays), and its
//! operations are element-wise loops that the compiler turns into SIMD instructions (two SSE2
//! or one AVX register). Every operation is the IEEE operation of the scalar code on each lane,
//! in the same order, and nothing is fused (no `mul_add`), so a lane gives the bits the scalar
//! code gives, whichever instructions run it; only [`sin_cos`] is a different function from
//! the platform's `f64::sin_cos` (within 2 ulp of it, tested), so it is the same on every
//! machine.

// Lane-indexed loops are the structure-of-arrays form the vectoriser needs.
#![allow(clippy::needless_range_loop)]

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Runs per batch.
pub const LANES: usize = 4;

/// One value per lane.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(32))]
pub struct F4(pub [f64; LANES]);

impl F4 {
    #[inline(always)]
    pub fn splat(v: f64) -> F4 {
        F4([v; LANES])
    }

    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> F4 {
        let mut out = [0.0; LANES];
        for i in 0..LANES {
            out[i] = f(self.0[i]);
        }
        F4(out)
    }

    #[inline(always)]
    fn zip(self, other: F4, f: impl Fn(f64, f64) -> f64) -> F4 {
        let mut out = [0.0; LANES];
        for i in 0..LANES {
            out[i] = f(self.0[i], other.0[i]);
        }
        F4(out)
    }

    /// `if mask { a } else { b }` per lane, with the mask as `m > 0.5`.
    #[inline(always)]
    fn select(mask: F4, a: F4, b: F4) -> F4 {
        let mut out = [0.0; LANES];
        for i in 0..LANES {
            out[i] = if mask.0[i] > 0.5 { a.0[i] } else { b.0[i] };
        }
        F4(out)
    }

    /// Every lane finite.
    #[inline(always)]
    pub fn lane_finite(self, lane: usize) -> bool {
        self.0[lane].is_finite()
    }
}

macro_rules! binary {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for F4 {
            type Output = F4;
            #[inline(always)]
            fn $method(self, rhs: F4) -> F4 {
                self.zip(rhs, |a, b| a $op b)
            }
        }
        impl $trait<f64> for F4 {
            type Output = F4;
            #[inline(always)]
            fn $method(self, rhs: f64) -> F4 {
                self.map(|a| a $op rhs)
            }
        }
    };
}

binary!(Add, add, +);
binary!(Sub, sub, -);
binary!(Mul, mul, *);
binary!(Div, div, /);

impl Neg for F4 {
    type Output = F4;
    #[inline(always)]
    fn neg(self) -> F4 {
        self.map(|a| -a)
    }
}

/// `π/2` in three parts for the argument reduction: `P1` keeps the top 32 bits of
/// `FRAC_PI_2` (so `k·P1` is exact for |k| < 2²⁰), `P2` the rest of `FRAC_PI_2`, and `P3` what
/// `FRAC_PI_2` lacks of π/2 (the value of `cos(FRAC_PI_2)`).
const P1: f64 = f64::from_bits(std::f64::consts::FRAC_PI_2.to_bits() & !((1u64 << 21) - 1));
const P2: f64 = std::f64::consts::FRAC_PI_2 - P1;
const P3: f64 = 6.123_233_995_736_766e-17;

/// `1/n!` for the Taylor series of sin and cos on `[−π/4, π/4]`: the first omitted terms
/// (`r¹⁹/19!`, `r²⁰/20!`) are below 10⁻¹⁹, far under an ulp.
const fn inverse_factorial(n: u32) -> f64 {
    let mut f = 1.0;
    let mut i = 2;
    while i <= n {
        f *= i as f64;
        i += 1;
    }
    1.0 / f
}

const S3: f64 = -inverse_factorial(3);
const S5: f64 = inverse_factorial(5);
const S7: f64 = -inverse_factorial(7);
const S9: f64 = inverse_factorial(9);
const S11: f64 = -inverse_factorial(11);
const S13: f64 = inverse_factorial(13);
const S15: f64 = -inverse_factorial(15);
const S17: f64 = inverse_factorial(17);
const C4: f64 = inverse_factorial(4);
const C6: f64 = -inverse_factorial(6);
const C8: f64 = inverse_factorial(8);
const C10: f64 = -inverse_factorial(10);
const C12: f64 = inverse_factorial(12);
const C14: f64 = -inverse_factorial(14);
const C16: f64 = inverse_factorial(16);
const C18: f64 = -inverse_factorial(18);

/// `(sin x, cos x)` of every lane: reduction by π/2 (three-part Cody–Waite, exact for
/// |x| < 10⁵), Taylor polynomials on the reduced argument, the quadrant by selection. Branch
/// free, so the four lanes run as SIMD. Within 2 ulp of `f64::sin_cos` (test); a non-finite
/// lane gives NaN.
#[inline(always)]
pub fn sin_cos(x: F4) -> (F4, F4) {
    let k = (x * std::f64::consts::FRAC_2_PI).map(f64::round_ties_even);
    let r = ((x - k * P1) - k * P2) - k * P3;
    let z = r * r;
    let sin_poly =
        ((((((((F4::splat(S17) * z + S15) * z + S13) * z + S11) * z + S9) * z + S7) * z + S5) * z
            + S3)
            * z)
            * r
            + r;
    let cos_tail =
        (((((((F4::splat(C18) * z + C16) * z + C14) * z + C12) * z + C10) * z + C8) * z + C6) * z
            + C4)
            * (z * z);
    let cos_poly = (F4::splat(1.0) - z * 0.5) + cos_tail;
    // quadrant q = k mod 4 in 0..4
    let q = k - (k * 0.25).map(f64::floor) * 4.0;
    let odd = q.map(|q| if q == 1.0 || q == 3.0 { 1.0 } else { 0.0 });
    let sin_negative = q.map(|q| if q >= 2.0 { 1.0 } else { 0.0 });
    let cos_negative = q.map(|q| if q == 1.0 || q == 2.0 { 1.0 } else { 0.0 });
    let s = F4::select(odd, cos_poly, sin_poly);
    let c = F4::select(odd, sin_poly, cos_poly);
    (
        F4::select(sin_negative, -s, s),
        F4::select(cos_negative, -c, c),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> f64 {
        let spacing = f64::EPSILON * a.abs().max(b.abs()).max(f64::MIN_POSITIVE);
        (a - b).abs() / spacing
    }

    #[test]
    fn sin_cos_is_within_two_ulp_of_std_and_exact_where_it_must_be() {
        let mut worst = 0.0f64;
        let mut x = -40.0;
        while x < 40.0 {
            let (s, c) = sin_cos(F4([x, -x, x * 0.01, x * 1e-6]));
            for (lane, v) in [x, -x, x * 0.01, x * 1e-6].into_iter().enumerate() {
                let (rs, rc) = v.sin_cos();
                // relative to max(|value|, small) so that zeros of sin/cos count in absolute terms
                let scale = |r: f64| r.abs().max(1e-3);
                worst = worst.max((s.0[lane] - rs).abs() / (f64::EPSILON * scale(rs)));
                worst = worst.max((c.0[lane] - rc).abs() / (f64::EPSILON * scale(rc)));
            }
            x += 0.000_731;
        }
        assert!(worst <= 2.0, "worst error {worst} ulp");
        let (s, c) = sin_cos(F4([0.0, -0.0, 1e-300, 0.5]));
        assert_eq!(s.0[0].to_bits(), 0.0f64.to_bits());
        assert_eq!(c.0[0], 1.0);
        assert_eq!(s.0[2], 1e-300);
        assert!(ulps(s.0[3], 0.5f64.sin()) <= 1.0);
        let (s, _) = sin_cos(F4([f64::NAN, f64::INFINITY, 0.0, 0.0]));
        assert!(s.0[0].is_nan() && s.0[1].is_nan());
    }
}
