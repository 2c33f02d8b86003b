//! One rounding for every result number a person reads (the terminal's tables, the progress
//! lines, report.md and report.html, `merge`, `compare`, the operator's screen): the number
//! as summary.json holds it (ten significant digits), rounded half away from zero on its
//! decimal digits, never `-0.0`. So the terminal and the report never disagree in the last
//! digit (13.95 is 14.0 everywhere, not 13.9 in one place because 13.95 is stored a hair
//! below it in binary).

use crate::output::summary::tidy;

/// `x` with `places` decimals, as the rule above says.
pub fn fixed(x: f64, places: usize) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    // the shortest decimal that reads back as the summary's number
    let text = format!("{}", tidy(x));
    let (neg, digits) = match text.strip_prefix('-') {
        Some(d) => (true, d),
        None => (false, text.as_str()),
    };
    let (whole, frac) = digits.split_once('.').unwrap_or((digits, ""));
    let mut kept: Vec<u8> = whole
        .bytes()
        .chain(frac.bytes().chain(std::iter::repeat(b'0')).take(places))
        .collect();
    // half away from zero: the first dropped digit decides
    if frac.as_bytes().get(places).is_some_and(|d| *d >= b'5') {
        let mut i = kept.len();
        loop {
            if i == 0 {
                kept.insert(0, b'1');
                break;
            }
            i -= 1;
            if kept[i] == b'9' {
                kept[i] = b'0';
            } else {
                kept[i] += 1;
                break;
            }
        }
    }
    let split = kept.len() - places;
    let mut out = String::with_capacity(kept.len() + 2);
    let zero = kept.iter().all(|d| *d == b'0');
    if neg && !zero {
        out.push('-');
    }
    out.push_str(std::str::from_utf8(&kept[..split]).unwrap_or("0"));
    if places > 0 {
        out.push('.');
        out.push_str(std::str::from_utf8(&kept[split..]).unwrap_or("0"));
    }
    out
}

/// One decimal (the tables' percentages and newtons).
pub fn one(x: f64) -> String {
    fixed(x, 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_away_from_zero_on_the_summarys_digits_and_no_negative_zero() {
        for (x, want) in [
            (13.95, "14.0"),
            (8.95, "9.0"),
            (494.15, "494.2"),
            (-13.95, "-14.0"),
            (-0.04, "0.0"),
            (-0.05, "-0.1"),
            (0.0, "0.0"),
            (-0.0, "0.0"),
            (78.0, "78.0"),
            (99.96, "100.0"),
            (-99.96, "-100.0"),
            (9.9499, "9.9"),
            // summary.json holds 9.95 (ten digits): its number decides
            (9.949_999_999_99, "10.0"),
            (1e-7, "0.0"),
            (123456.789, "123456.8"),
        ] {
            assert_eq!(one(x), want, "{x}");
        }
        assert_eq!(fixed(2.5, 0), "3");
        assert_eq!(fixed(-2.5, 0), "-3");
        assert_eq!(fixed(0.125, 2), "0.13");
        assert_eq!(one(f64::NAN), "NaN");
        // a value a hair off the summary's digit rounds as the summary's number does
        assert_eq!(one(13.95 - 1e-12), one(13.95));
    }

    proptest::proptest! {
        /// Within half a step of the true value, and never `-0.0`.
        #[test]
        fn close_to_the_value(x in -1e6f64..1e6) {
            let s = one(x);
            let back: f64 = s.parse().unwrap();
            proptest::prop_assert!((back - x).abs() <= 0.05 + 1e-6 * x.abs(), "{} {}", x, s);
            proptest::prop_assert!(s != "-0.0");
        }
    }
}
