//! exp(x) in pure arithmetic for the plant's smooth functions (friction's tanh and Stribeck
//! bump): the same bits on every CPU like libm, about three times cheaper than `libm::exp`
//! for the ranges the model uses. Table method: x = (32m + j)·ln2/32 + r, |r| ≤ ln2/64,
//! exp(x) = 2^m · 2^(j/32) · P(r) with P the degree-6 Taylor polynomial (truncation below
//! 4e-18 relative); the table entries are 2^(j/32) correctly rounded. Outside
//! [−708, 709] (subnormal results, overflow) it defers to `libm::exp`.

/// 2^(j/32), j = 0..31, correctly rounded.
const TWO_POW_J_32: [f64; 32] = [
    f64::from_bits(0x3ff0000000000000),
    f64::from_bits(0x3ff059b0d3158574),
    f64::from_bits(0x3ff0b5586cf9890f),
    f64::from_bits(0x3ff11301d0125b51),
    f64::from_bits(0x3ff172b83c7d517b),
    f64::from_bits(0x3ff1d4873168b9aa),
    f64::from_bits(0x3ff2387a6e756238),
    f64::from_bits(0x3ff29e9df51fdee1),
    f64::from_bits(0x3ff306fe0a31b715),
    f64::from_bits(0x3ff371a7373aa9cb),
    f64::from_bits(0x3ff3dea64c123422),
    f64::from_bits(0x3ff44e086061892d),
    f64::from_bits(0x3ff4bfdad5362a27),
    f64::from_bits(0x3ff5342b569d4f82),
    f64::from_bits(0x3ff5ab07dd485429),
    f64::from_bits(0x3ff6247eb03a5585),
    f64::from_bits(0x3ff6a09e667f3bcd),
    f64::from_bits(0x3ff71f75e8ec5f74),
    f64::from_bits(0x3ff7a11473eb0187),
    f64::from_bits(0x3ff82589994cce13),
    f64::from_bits(0x3ff8ace5422aa0db),
    f64::from_bits(0x3ff93737b0cdc5e5),
    f64::from_bits(0x3ff9c49182a3f090),
    f64::from_bits(0x3ffa5503b23e255d),
    f64::from_bits(0x3ffae89f995ad3ad),
    f64::from_bits(0x3ffb7f76f2fb5e47),
    f64::from_bits(0x3ffc199bdd85529c),
    f64::from_bits(0x3ffcb720dcef9069),
    f64::from_bits(0x3ffd5818dcfba487),
    f64::from_bits(0x3ffdfc97337b9b5f),
    f64::from_bits(0x3ffea4afa2a490da),
    f64::from_bits(0x3fff50765b6e4540),
];
/// 32/ln 2.
const INV_STEP: f64 = f64::from_bits(0x40471547652b82fe);
/// ln2/32 split so that k·HI is exact for |k| < 2^20 (Cody and Waite).
const STEP_HI: f64 = f64::from_bits(0x3f962e42fec00000);
const STEP_LO: f64 = f64::from_bits(0x3dad1cf79abc9e3b);
/// 1.5·2^52: adding it rounds to an integer held in the low bits of the mantissa.
const ROUND_SHIFT: f64 = 6_755_399_441_055_744.0;

/// e^x, within 1 ulp of the correctly rounded value in [−708, 709].
#[inline]
pub fn exp(x: f64) -> f64 {
    if !(-708.0..=709.0).contains(&x) {
        return libm::exp(x);
    }
    let shifted = x * INV_STEP + ROUND_SHIFT;
    let k = shifted.to_bits() as i64 as i32;
    let kf = shifted - ROUND_SHIFT;
    let r = (x - kf * STEP_HI) - kf * STEP_LO;
    let r2 = r * r;
    // P(r) − 1 = r + r²/2 + … + r⁶/720, in pairs (a shorter dependency chain); the 1 is added
    // last, to the table entry, so that r's low bits are not rounded away
    let q = r + r2
        * ((0.5 + r * (1.0 / 6.0)) + r2 * ((1.0 / 24.0 + r * (1.0 / 120.0)) + r2 * (1.0 / 720.0)));
    let t = TWO_POW_J_32[(k & 31) as usize];
    let scale = f64::from_bits(((i64::from(k >> 5) + 1023) as u64) << 52);
    (t + t * q) * scale
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn the_table_is_two_to_the_j_over_32() {
        for (j, t) in TWO_POW_J_32.iter().enumerate() {
            assert!(ulps(*t, libm::exp2(j as f64 / 32.0)) <= 1, "j = {j}");
        }
    }

    #[test]
    fn exact_points_and_edges() {
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-0.0), 1.0);
        assert!(ulps(exp(1.0), std::f64::consts::E) <= 1);
        assert!(ulps(exp(-708.0), libm::exp(-708.0)) <= 2);
        assert!(ulps(exp(709.0), libm::exp(709.0)) <= 2);
        assert_eq!(exp(-800.0), 0.0);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        assert!(exp(f64::NAN).is_nan());
        assert_eq!(exp(1000.0), f64::INFINITY);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]
        /// Against libm (an independent implementation, fdlibm's): at most 2 ulp apart.
        #[test]
        fn within_two_ulp_of_libm(x in -708.0f64..709.0) {
            let (a, b) = (exp(x), libm::exp(x));
            prop_assert!(ulps(a, b) <= 2, "x = {x}: {a:e} vs {b:e}");
        }

        #[test]
        fn within_two_ulp_of_libm_near_zero(x in -1.0f64..1.0) {
            prop_assert!(ulps(exp(x), libm::exp(x)) <= 2, "x = {x}");
        }
    }
}
