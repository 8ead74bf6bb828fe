//! Angles folded into one period, bit for bit what `f64::floor` and `f64::rem_euclid` give, but
//! without their slow paths: on the default x86-64 target `floor` is a libm call (no SSE4.1
//! `roundsd`) and `%` the soft `fmod`, which walks the quotient bit by bit. Every substep folds
//! the crank angle and each contact's pinion angle: the two calls were 3 % of a lockstep case.

/// Below this magnitude an `f64` may have a fraction, and an `i64` holds it whole.
const FRACTION_LIMIT: f64 = 4_503_599_627_370_496.0; // 2^52

/// `u.floor()`, bit for bit.
#[inline]
pub fn floor(u: f64) -> f64 {
    let may_have_fraction = u.abs() < FRACTION_LIMIT;
    if !may_have_fraction {
        // Already whole, infinite or NaN: what floor gives.
        return u.floor();
    }
    let whole = u as i64 as f64; // rounds towards zero, exactly
    if whole > u {
        whole - 1.0
    } else if whole == 0.0 {
        // [0, 1) or −0: floor keeps the zero's sign.
        0.0f64.copysign(u)
    } else {
        whole
    }
}

/// `x.rem_euclid(period)` for a positive finite `period`, bit for bit.
///
/// For `x > 0` the remainder `x − q period` with `q = floor(x / period)` is exact in `f64` (as
/// `fmod`'s always is), so one fused multiply-add gives it. The rounded quotient is never below
/// the true one (rounding is monotonic and whole numbers are exact) but can be one above it: the
/// negative result shows that, and the next whole number down is then exact.
#[inline]
pub fn rem_euclid(x: f64, period: f64) -> f64 {
    let q = floor(x / period);
    // Zeros keep their sign through `%`: they, negatives and the rest take the slow path.
    let exact_by_fma = x > 0.0 && q < FRACTION_LIMIT && period > 0.0 && period.is_finite();
    if !exact_by_fma {
        return x.rem_euclid(period);
    }
    let r = (-q).mul_add(period, x);
    if r < 0.0 {
        (1.0 - q).mul_add(period, x)
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn same(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// Values around every kind of edge: zeros of both signs, subnormals, halves, integers and
    /// their neighbours, multiples of π and their neighbours, huge and non-finite values.
    fn samples() -> Vec<f64> {
        let mut v = vec![
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            0.5,
            -0.5,
            FRACTION_LIMIT,
            -FRACTION_LIMIT,
            FRACTION_LIMIT - 0.5,
            -(FRACTION_LIMIT - 0.5),
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for k in -2000i32..2000 {
            for base in [f64::from(k), f64::from(k) * PI, f64::from(k) * 977.3 * PI] {
                v.extend([base, base.next_up(), base.next_down()]);
            }
        }
        let mut x: f64 = 1e-12;
        while x < 1e12 {
            v.extend([x, -x, x * PI, x.next_up() * PI]);
            x *= 1.013;
        }
        v
    }

    #[test]
    fn floor_is_bit_for_bit_the_std_floor() {
        for u in samples() {
            assert!(
                same(floor(u), u.floor()),
                "floor({u:e}): {} against {}",
                floor(u),
                u.floor()
            );
        }
    }

    #[test]
    fn rem_euclid_is_bit_for_bit_the_std_rem_euclid() {
        for period in [PI, 1.0, 2.0 * PI, 0.1, 1e-3] {
            for x in samples() {
                let (fast, std) = (rem_euclid(x, period), x.rem_euclid(period));
                assert!(
                    same(fast, std),
                    "{x:e} rem {period}: {fast:e} against {std:e}"
                );
            }
        }
    }
}
