//! A run log's CSV row: every number with a fixed count of decimals, set per column at (or
//! finer than) the resolution of the signal it logs, written by an integer formatter instead
//! of a general float formatter. The shortest round-trip form (`0.009000000000000001`,
//! `-7.3635724522733635e-6`) was half the cost of a campaign's logs and carried digits no
//! sensor has; a fixed column is cheaper, shorter and reads the same in every row. Rows are
//! appended to a byte buffer (no field needs quoting; the `csv` crate reads them back in a
//! test). The header is `CycleRecord`'s serde field names (a test holds the two together).

use crate::rt::record::CycleRecord;

/// How one numeric column is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column {
    pub name: &'static str,
    /// Digits after the decimal point.
    pub decimals: u32,
    /// What sets the resolution (for the CSV reference).
    pub why: &'static str,
}

const fn col(name: &'static str, decimals: u32, why: &'static str) -> Column {
    Column {
        name,
        decimals,
        why,
    }
}

const FORCE: &str = "1 mN; the load cell's PDO step is 10 mN";
const POSITION: &str = "10 nm; the position sensors' PDO step is 100 nm";
const PRESSURE: &str = "1 Pa; the pressure PDO step is 400 Pa";
const VOLTS: &str = "0.1 µV; the valve set-point's step is 610 µV, Gcf2's share can be µV";

/// The numeric columns in the order of the row (between the text and integer ones).
pub const NUMERIC: [Column; 20] = [
    col("force_ref_n", 3, FORCE),
    col("force_n", 3, FORCE),
    col("force_error_n", 3, FORCE),
    col("x_d_ref_m", 8, POSITION),
    col("x_d_m", 8, POSITION),
    col("x_t_m", 8, POSITION),
    col("p_a_t_pa", 0, PRESSURE),
    col("p_b_t_pa", 0, PRESSURE),
    col("p_a_d_pa", 0, PRESSURE),
    col("p_b_d_pa", 0, PRESSURE),
    col("p_s_pa", 0, PRESSURE),
    col("u_t_v", 7, VOLTS),
    col("u_d_v", 7, VOLTS),
    col("u_pid_v", 7, VOLTS),
    col("u_cf1_v", 7, VOLTS),
    col("u_cf2_v", 7, VOLTS),
    col("u_ff_v", 7, VOLTS),
    col("kp_gain", 6, "1e-6 of the P gain (Gcf3 tunes it)"),
    col("k_adapt_pa", 3, "1 mPa of Gcf2's adaptive gain"),
    col(
        "lateness_us",
        3,
        "1 ns of wake-up lateness (0 in lock-step)",
    ),
];

/// `time_s`: the cycle's time, 1 µs (loop periods are whole µs).
pub const TIME_DECIMALS: u32 = 6;

/// The widest number the formatter writes (`-1.7976931348623157e308`).
pub const WIDEST_NUMBER: usize = 23;

/// |v|·10^decimals at or above this is written in exponent form: below 2^52 every f64 has a
/// fractional part to round by (above it, adding 0.5 would itself round to even).
const EXACT_LIMIT: f64 = 4_503_599_627_370_496.0;

/// "00", "01", … "99".
const PAIRS: &[u8; 200] = b"0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

const POW10: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];

/// `v` with `decimals` digits after the point, into `buf`: v·10^decimals rounded half away
/// from zero (so a value within an ulp of a decimal tie, 1.0005 stored as 1.000499…, may go
/// either way, one step at most); a
/// value that rounds to zero is `0.000` (never `-0.000`); NaN and ±inf as `NaN`, `inf`,
/// `-inf`; a magnitude too large for the fixed form in exponent form. Returns the bytes.
pub fn fixed(buf: &mut [u8; 32], v: f64, decimals: u32) -> &[u8] {
    let d = decimals.min(9) as usize;
    let scaled = v * POW10[d];
    if !scaled.is_finite() || scaled.abs() >= EXACT_LIMIT {
        return fallback(buf, v);
    }
    // half away from zero without a libm call: `as` truncates toward zero, and below 2^52
    // the fractional part is exact (0.49999999999999994 stays below a half)
    let whole = scaled as i64;
    let n = if (scaled - whole as f64).abs() >= 0.5 {
        whole + if scaled < 0.0 { -1 } else { 1 }
    } else {
        whole
    };
    let mut digits = n.unsigned_abs();
    let mut end = buf.len();
    let mut left = d;
    while left >= 2 {
        end -= 2;
        let pair = (digits % 100) as usize * 2;
        buf[end..end + 2].copy_from_slice(&PAIRS[pair..pair + 2]);
        digits /= 100;
        left -= 2;
    }
    if left == 1 {
        end -= 1;
        buf[end] = b'0' + (digits % 10) as u8;
        digits /= 10;
    }
    if d > 0 {
        end -= 1;
        buf[end] = b'.';
    }
    // the whole part by pairs too (a digit at a time was most of the recorder's time)
    while digits >= 100 {
        end -= 2;
        let pair = (digits % 100) as usize * 2;
        buf[end..end + 2].copy_from_slice(&PAIRS[pair..pair + 2]);
        digits /= 100;
    }
    if digits >= 10 {
        end -= 2;
        let pair = digits as usize * 2;
        buf[end..end + 2].copy_from_slice(&PAIRS[pair..pair + 2]);
    } else {
        end -= 1;
        buf[end] = b'0' + digits as u8;
    }
    if n < 0 {
        end -= 1;
        buf[end] = b'-';
    }
    &buf[end..]
}

fn fallback(buf: &mut [u8; 32], v: f64) -> &[u8] {
    use std::io::Write;
    let text = if v.is_nan() {
        "NaN".to_string()
    } else if v.is_infinite() {
        (if v > 0.0 { "inf" } else { "-inf" }).to_string()
    } else {
        format!("{v:e}")
    };
    let mut cursor = std::io::Cursor::new(&mut buf[..]);
    let _ = cursor.write_all(text.as_bytes());
    let n = cursor.position() as usize;
    &buf[..n]
}

/// An unsigned integer in decimal.
fn integer(buf: &mut [u8; 32], mut n: u64) -> &[u8] {
    let mut end = buf.len();
    loop {
        end -= 1;
        buf[end] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    &buf[end..]
}

/// The header line's fields.
pub fn header() -> Vec<&'static str> {
    let mut h = vec!["cycle", "time_s", "phase", "window"];
    h.extend(NUMERIC.iter().map(|c| c.name));
    h.extend(["limit_tripped", "missing_frames", "missed_periods"]);
    h
}

/// The numeric fields of `r` in `NUMERIC`'s order.
fn numbers(r: &CycleRecord) -> [f64; 20] {
    [
        r.force_ref_n,
        r.force_n,
        r.force_error_n,
        r.x_d_ref_m,
        r.x_d_m,
        r.x_t_m,
        r.p_a_t_pa,
        r.p_b_t_pa,
        r.p_a_d_pa,
        r.p_b_d_pa,
        r.p_s_pa,
        r.u_t_v,
        r.u_d_v,
        r.u_pid_v,
        r.u_cf1_v,
        r.u_cf2_v,
        r.u_ff_v,
        r.kp_gain,
        r.k_adapt_pa,
        r.lateness_us,
    ]
}

/// Appends the header line. Every field of a row is a number or a snake_case name: none
/// needs CSV quoting (a test reads the rows back with the `csv` crate's reader).
pub fn append_header(out: &mut Vec<u8>) {
    out.extend_from_slice(header().join(",").as_bytes());
    out.push(b'\n');
}

/// Appends `r`'s row with its line end.
pub fn append_row(out: &mut Vec<u8>, r: &CycleRecord) {
    let mut buf = [0u8; 32];
    let field = |out: &mut Vec<u8>, bytes: &[u8], last: bool| {
        out.extend_from_slice(bytes);
        out.push(if last { b'\n' } else { b',' });
    };
    field(out, integer(&mut buf, r.cycle), false);
    field(out, fixed(&mut buf, r.time_s, TIME_DECIMALS), false);
    field(out, r.phase.name().as_bytes(), false);
    field(out, if r.window { b"true" } else { b"false" }, false);
    for (c, v) in NUMERIC.iter().zip(numbers(r)) {
        field(out, fixed(&mut buf, v, c.decimals), false);
    }
    field(
        out,
        r.limit_tripped.map_or("", |l| l.name()).as_bytes(),
        false,
    );
    field(out, integer(&mut buf, u64::from(r.missing_frames)), false);
    field(out, integer(&mut buf, u64::from(r.missed_periods)), true);
}

/// The bytes of `r`'s row (with the header line when `with_header`).
pub fn row_bytes(r: &CycleRecord, with_header: bool) -> u64 {
    let mut out = Vec::new();
    if with_header {
        append_header(&mut out);
    }
    append_row(&mut out, r);
    out.len() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn text(v: f64, d: u32) -> String {
        let mut b = [0u8; 32];
        String::from_utf8(fixed(&mut b, v, d).to_vec()).unwrap()
    }

    #[test]
    fn fixed_decimals_as_a_person_writes_them() {
        assert_eq!(text(0.0, 3), "0.000");
        assert_eq!(text(-0.0, 3), "0.000");
        assert_eq!(text(-0.0004, 3), "0.000", "no -0.000");
        assert_eq!(text(0.009000000000000001, 6), "0.009000");
        assert_eq!(text(29.330000000000002, 3), "29.330");
        assert_eq!(text(-29.33, 3), "-29.330");
        assert_eq!(text(0.0005453999999999999, 8), "0.00054540");
        assert_eq!(text(-7.3635724522733635e-6, 7), "-0.0000074");
        assert_eq!(text(5254000.0, 0), "5254000");
        assert_eq!(text(-3.0, 0), "-3");
        assert_eq!(text(0.4, 0), "0");
        assert_eq!(text(0.5, 0), "1", "half away from zero");
        assert_eq!(text(-2.5, 0), "-3");
        assert_eq!(text(1234.5678, 2), "1234.57");
        assert_eq!(text(0.999, 2), "1.00");
        assert_eq!(text(f64::NAN, 3), "NaN");
        assert_eq!(text(f64::INFINITY, 3), "inf");
        assert_eq!(text(f64::NEG_INFINITY, 3), "-inf");
        assert_eq!(text(1e300, 3), "1e300");
        assert_eq!(text(-f64::MAX, 3).len(), WIDEST_NUMBER);
        assert_eq!(text(2.2250738585072014e-308, 8), "0.00000000");
        // just below a half stays below; the last integers of the fixed form are exact
        assert_eq!(text(0.49999999999999994, 0), "0");
        assert_eq!(text(-0.49999999999999994, 0), "0");
        assert_eq!(text(4_503_599_627_370_495.0, 0), "4503599627370495");
        assert_eq!(text(4_503_599_627_370_497.0, 0), "4.503599627370497e15");
    }

    #[test]
    fn the_header_is_the_records_serde_names() {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(CycleRecord::filled(0.0)).unwrap();
        let serde = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let serde_header = serde.lines().next().unwrap();
        assert_eq!(serde_header, header().join(","));
    }

    #[test]
    fn the_csv_crate_reads_the_rows_back() {
        let mut out = Vec::new();
        append_header(&mut out);
        let mut r = CycleRecord::filled(-12.3456789);
        r.limit_tripped = Some(bench_config::LimitId::ALL[0]);
        r.window = true;
        append_row(&mut out, &r);
        append_row(&mut out, &CycleRecord::filled(f64::NAN));
        let mut rd = csv::Reader::from_reader(&out[..]);
        let names: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
        assert_eq!(names, header());
        let rows: Vec<csv::StringRecord> = rd.records().map(Result::unwrap).collect();
        assert_eq!(rows.len(), 2);
        let at = |name: &str| names.iter().position(|n| n == name).unwrap();
        assert_eq!(&rows[0][at("force_n")], "-12.346");
        assert_eq!(&rows[0][at("x_t_m")], "-12.34567890");
        assert_eq!(&rows[0][at("p_s_pa")], "-12");
        assert_eq!(&rows[0][at("window")], "true");
        assert_eq!(
            &rows[0][at("limit_tripped")],
            bench_config::LimitId::ALL[0].name()
        );
        assert_eq!(&rows[1][at("u_t_v")], "NaN");
        assert!(rows.iter().all(|r| r.len() == names.len()));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(5000))]
        /// Read back, the number is the value rounded to the column's step (the parser is
        /// Rust's own, not this formatter's); never wider than the widest.
        #[test]
        fn reads_back_within_half_a_step(v in -1e6f64..1e6, d in 0u32..=8) {
            // in fixed form while |v|·10^d < 2^53 (beyond, exponent form: tested below)
            prop_assume!(v.abs() * 10f64.powi(d as i32) < EXACT_LIMIT);
            let t = text(v, d);
            prop_assert!(t.len() <= WIDEST_NUMBER);
            let back: f64 = t.parse().unwrap();
            let step = 10f64.powi(-(d as i32));
            prop_assert!((back - v).abs() <= 0.5 * step * (1.0 + 1e-9) + v.abs() * 1e-15,
                "{v} at {d}: {t}");
            if d > 0 {
                prop_assert_eq!(t.split('.').nth(1).map(str::len), Some(d as usize));
            }
        }

        #[test]
        fn any_float_is_written_and_bounded(bits in any::<u64>(), d in 0u32..=8) {
            let t = text(f64::from_bits(bits), d);
            prop_assert!(!t.is_empty() && t.len() <= WIDEST_NUMBER, "{t}");
        }
    }
}
