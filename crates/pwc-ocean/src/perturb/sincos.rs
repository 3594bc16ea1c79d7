//! sin and cos of one angle together, for the random Fourier features of [`super`] (128 angles
//! per velocity evaluation: the ensemble's hot loop, where libm's separate `sin` and `cos` took
//! half of the float ensemble's solve time). The classic fdlibm method: Cody-Waite reduction of
//! the angle by n pi/2 (pi/2 in three 33-bit parts, exact for |n| < 2^20), then its minimax
//! polynomials for sin and cos on [-pi/4, pi/4] (`__kernel_sin`, `__kernel_cos`, error below
//! 1 ulp there), the quadrant chosen by n mod 4 from the bits. One reduction for both, no table,
//! no branch but the (predictable) range test. Angles beyond [`REDUCED_RANGE`] rad (or
//! not finite) go to the standard library.

/// |a| (rad) up to which the three-part reduction is exact (n = a 2/pi below 2^19).
pub const REDUCED_RANGE: f64 = 8.0e5;

const PIO2_1: f64 = 1.570_796_326_734_125_614_17e+00;
const PIO2_2: f64 = 6.077_100_506_303_965_976_6e-11;
const PIO2_3: f64 = 2.022_266_248_711_166_455_8e-21;
const PIO2_3T: f64 = 8.478_427_660_368_899_569_97e-32;

/// (sin a, cos a) for an angle a in radians (within about 1 ulp of the exact values).
#[inline]
pub fn sin_cos(a: f64) -> (f64, f64) {
    if !(a.abs() <= REDUCED_RANGE) {
        return a.sin_cos();
    }
    reduced(a)
}

/// [`sin_cos`] for |a| <= [`REDUCED_RANGE`] (not checked), without any branch: integer and
/// floating-point operations only, so a loop over angles vectorises.
#[inline(always)]
pub fn reduced(a: f64) -> (f64, f64) {
    // n = round(a 2/pi) by the 1.5 2^52 shifter: the low bits of t's mantissa are n mod 4.
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    let t = a * std::f64::consts::FRAC_2_PI + SHIFTER;
    let q = t.to_bits();
    let n = t - SHIFTER;
    let r = ((a - n * PIO2_1) - n * PIO2_2) - n * PIO2_3 - n * PIO2_3T;
    let (s, c) = (kernel_sin(r).to_bits(), kernel_cos(r).to_bits());
    // Quadrant n mod 4 by bit masks: odd swaps sin and cos, the signs are bit 1 of n and n + 1.
    let odd = 0u64.wrapping_sub(q & 1);
    let (s, c) = ((s & !odd) | (c & odd), (c & !odd) | (s & odd));
    let sin_sign = (q & 2) << 62;
    let cos_sign = (q.wrapping_add(1) & 2) << 62;
    (f64::from_bits(s ^ sin_sign), f64::from_bits(c ^ cos_sign))
}

/// sin r for |r| <= pi/4 (fdlibm's `__kernel_sin` without the tail term).
#[inline]
fn kernel_sin(r: f64) -> f64 {
    const S1: f64 = -1.666_666_666_666_663_243_48e-01;
    const S2: f64 = 8.333_333_333_322_489_461_24e-03;
    const S3: f64 = -1.984_126_982_985_794_931_34e-04;
    const S4: f64 = 2.755_731_370_707_006_767_89e-06;
    const S5: f64 = -2.505_076_025_340_686_341_95e-08;
    const S6: f64 = 1.589_690_995_211_550_102_21e-10;
    let z = r * r;
    let p = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
    r + z * r * (S1 + z * p)
}

/// cos r for |r| <= pi/4 (fdlibm's `__kernel_cos`: 1 - z/2 summed with its rounding error).
#[inline]
fn kernel_cos(r: f64) -> f64 {
    const C1: f64 = 4.166_666_666_666_660_190_37e-02;
    const C2: f64 = -1.388_888_888_887_410_957_49e-03;
    const C3: f64 = 2.480_158_728_947_672_941_78e-05;
    const C4: f64 = -2.755_731_435_139_066_330_35e-07;
    const C5: f64 = 2.087_572_321_298_174_827_90e-09;
    const C6: f64 = -1.135_964_755_778_819_482_65e-11;
    let z = r * r;
    let p = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + z * p)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the standard library over the angles the perturbation meets (and beyond the
    /// reduced range, where it is the standard library): within 2 ulp of 1.
    #[test]
    fn agrees_with_the_standard_library() {
        let mut worst = 0.0f64;
        let mut a = -2.0e4;
        while a < 2.0e4 {
            let (s, c) = sin_cos(a);
            worst = worst.max((s - a.sin()).abs()).max((c - a.cos()).abs());
            a += 0.012_345_678_9;
        }
        assert!(worst < 4.5e-16, "worst difference {worst}");
        for a in [0.0, -0.0, 1e-300, 0.785, 1e6, -3e7] {
            let (s, c) = sin_cos(a);
            assert!(
                (s - a.sin()).abs() < 1e-15 && (c - a.cos()).abs() < 1e-15,
                "{a}"
            );
        }
        assert!(sin_cos(f64::NAN).0.is_nan());
    }
}
