//! The fast `%.9g` and `atof` of `radcal::util::cfmt` give exactly what glibc's `snprintf` and
//! `strtod` give: random bit patterns, exact ties, `%g` thresholds, long and junk-suffixed
//! decimal strings, checked against the C library itself.

use std::ffi::{CString, c_char};

use proptest::prelude::*;
use radcal::util::cfmt;

unsafe extern "C" {
    fn strtod(s: *const c_char, end: *mut *mut c_char) -> f64;
}

/// glibc `strtod(s, NULL)` on the whole of `s` (up to a NUL).
fn c_strtod(s: &[u8]) -> f64 {
    let end = s.iter().position(|&b| b == 0).unwrap_or(s.len());
    let c = CString::new(&s[..end]).unwrap();
    // SAFETY: `c` is NUL-terminated; a null end pointer is allowed.
    unsafe { strtod(c.as_ptr(), std::ptr::null_mut()) }
}

/// `%.9g` of `v`, fast path against glibc.
fn check_g9(v: f64) {
    let mut a = [0u8; 32];
    let mut b = [0u8; 32];
    let fast = cfmt::g9_bytes(v, &mut a);
    let libc = cfmt::g9_bytes_libc(v, &mut b);
    assert_eq!(
        std::str::from_utf8(fast).unwrap(),
        std::str::from_utf8(libc).unwrap(),
        "%.9g of {v:e} (bits {:#018x})",
        v.to_bits()
    );
    assert_eq!(cfmt::format(c"%.9g", v).as_bytes(), fast);
}

/// `v` and its neighbours a few ulps either side.
fn check_g9_around(v: f64) {
    let (mut lo, mut hi) = (v, v);
    check_g9(v);
    for _ in 0..3 {
        lo = lo.next_down();
        hi = hi.next_up();
        check_g9(lo);
        check_g9(hi);
        check_g9(-lo);
        check_g9(-hi);
    }
}

/// `atof` and `atof_terminated`, fast path against glibc, bit for bit.
fn check_atof(s: &[u8]) {
    let want = c_strtod(s).to_bits();
    let show = String::from_utf8_lossy(s);
    assert_eq!(cfmt::atof(s).to_bits(), want, "atof({show:?})");
    let mut t = s.to_vec();
    t.push(0);
    t.extend_from_slice(b"9e9 junk");
    assert_eq!(
        cfmt::atof_terminated(&t).to_bits(),
        want,
        "atof_terminated({show:?})"
    );
}

#[test]
fn g9_specials() {
    for (v, s) in [
        (0.0, "0"),
        (-0.0, "-0"),
        (f64::INFINITY, "inf"),
        (f64::NEG_INFINITY, "-inf"),
        (f64::NAN.abs(), "nan"),
        (-f64::NAN.abs(), "-nan"),
        (f64::from_bits(0x7ff0_0000_0000_0001), "nan"),
        (f64::from_bits(0xfff0_0000_0000_0001), "-nan"),
        (1.0, "1"),
        (0.1, "0.1"),
        (1e-5, "1e-05"),
        (1e-4, "0.0001"),
        (123_456_789.0, "123456789"),
        (999_999_999.5, "1e+09"),
        (1e100, "1e+100"),
        (f64::MAX, "1.79769313e+308"),
        (5e-324, "4.94065646e-324"),
    ] {
        assert_eq!(cfmt::g9(v), s);
        check_g9(v);
    }
}

#[test]
fn g9_thresholds() {
    let mut vals = vec![
        1e-5,
        9.99999999e-5,
        9.999999995e-5,
        9.9999999949e-5,
        9.9999999951e-5,
        1e-4,
        0.00010000000005,
        999_999_999.5,
        999_999_999.499_999,
        999_999_999.0,
        1e9,
        99_999_999.95,
        99_999_999.949_999,
        9.999999995,
        0.5,
        1.5,
        2.5,
        f64::MAX,
        f64::MIN_POSITIVE,
        f64::MIN_POSITIVE.next_down(),
        f64::from_bits(1),
        9_007_199_254_740_992.0,
        9_007_199_254_740_993.0,
        4_503_599_627_370_496.5,
        1e-14,
        1e-15,
        2f64.powi(128),
        1e38,
        1e39,
    ];
    for k in -1074..=1023 {
        vals.push(2f64.powi(k));
        vals.push(2f64.powi(k) * 3.0);
    }
    for k in -330..=310 {
        for m in [
            "1",
            "9.99999999",
            "9.999999995",
            "9.9999999950000001",
            "5",
            "1.000000005",
        ] {
            vals.push(format!("{m}e{k}").parse().unwrap());
        }
    }
    for v in vals {
        check_g9_around(v);
    }
}

#[test]
fn g9_ties() {
    // Exact decimal ties at the 10th significant digit: D * 10^j (D ending in 5, j >= 0) and
    // m / 2^s with m * 5^s a 10-digit number (then it ends in 5).
    let mut n = 0;
    for j in 0..=22u32 {
        let p5 = 5u64.pow(j);
        for d in (1_000_000_005u64..10_000_000_000).step_by(99_990_001) {
            let d = d / 10 * 10 + 5;
            let Some(m) = d.checked_mul(p5).filter(|&m| m < 1 << 53) else {
                continue;
            };
            let v = m as f64 * 2f64.powi(j as i32);
            assert_eq!(v, format!("{d}e{j}").parse::<f64>().unwrap());
            check_g9_around(v);
            n += 1;
        }
    }
    for s in 1..=14u32 {
        let p5 = 5u64.pow(s);
        let lo = 1_000_000_000u64.div_ceil(p5);
        let hi = 10_000_000_000u64 / p5;
        let step = ((hi - lo) / 2000).max(1);
        let mut m = lo | 1;
        while m * p5 < 10_000_000_000 {
            let v = m as f64 / 2f64.powi(s as i32);
            check_g9_around(v);
            check_g9_around(v * 1e-5);
            n += 1;
            m += 2 * step;
        }
    }
    assert!(n > 1000, "{n} ties");
    for v in [
        1_234_567_895.0,
        1_234_567_885.0,
        0.123_456_789_5,
        2.5,
        12_345_678.25,
    ] {
        check_g9(v);
    }
}

#[test]
fn g9_integers() {
    for i in 0..200_000u64 {
        check_g9(i as f64);
        check_g9((i * 9_999_991) as f64);
        check_g9(((1u64 << 53) - i) as f64);
        check_g9(((1u64 << 53) + 2 * i) as f64);
    }
}

#[test]
fn atof_edges() {
    for s in [
        "",
        "-",
        "+",
        ".",
        "-.",
        "+.e5",
        ".e5",
        "e5",
        "-0",
        "+0",
        "-0.0e-999",
        "0e99999999999",
        "-0x",
        "0x",
        "0x1p3",
        "-0X1.8p1",
        "0x.8",
        "0xg",
        "inf",
        "-INF",
        "infinity",
        "-Infinity",
        "infx",
        "nan",
        "-nan",
        "NaN(123)",
        "nan(",
        "nanx",
        "1e",
        "1e+",
        "1e-",
        "1E5",
        "1e+5x",
        "1e-5",
        ".5",
        "5.",
        "5.e3",
        "5..",
        "  \t\n\x0b\x0c\r42",
        "\u{a0}1",
        "1,5",
        "--1",
        "+-1",
        "1e400",
        "-1e400",
        "1e308",
        "1.7976931348623157e308",
        "1.7976931348623158e308",
        "1.797693134862315807937289714053e308",
        "2.2250738585072014e-308",
        "2.2250738585072011e-308",
        "4.9406564584124654e-324",
        "2.4703282292062327e-324",
        "2.4703282292062328e-324",
        "2.4703282292062327208828439643411e-324",
        "1e-400",
        "-1e-400",
        "9007199254740993",
        "9007199254740992.5",
        "9007199254740993.0000000001",
        "123456789012345678901234567890",
        "0.000000000000000000000000000001",
        "1e-22",
        "1e22",
        "1e23",
        "8.988465674311579e307",
        "0.1",
        "0.2",
        "0.3",
        "3.14159",
        "1e99999999999999999999",
        "1e-99999999999999999999",
        "00000000000000000000001",
        "1.00000000000000000000000000000000000000001",
        "7.2057594037927933e16",
        "\u{0}5",
        "5\u{0}6",
    ] {
        check_atof(s.as_bytes());
    }
    let long_zeros = format!("0.{}1e400", "0".repeat(1000));
    check_atof(long_zeros.as_bytes());
    let long_ones = format!("{}e-1000", "1".repeat(1500));
    check_atof(long_ones.as_bytes());
    assert_eq!(cfmt::atof(b"-").to_bits(), 0.0f64.to_bits());
    assert_eq!(cfmt::atof(b"-0").to_bits(), (-0.0f64).to_bits());
}

/// The exact decimal expansion of `n * 2^k`.
fn exact_decimal(n: u64, k: i32) -> String {
    // Little-endian base-10 digits.
    let mut d: Vec<u8> = n.to_string().bytes().rev().map(|c| c - b'0').collect();
    let (mul, times) = if k >= 0 { (2, k) } else { (5, -k) };
    for _ in 0..times {
        let mut carry = 0;
        for x in d.iter_mut() {
            let t = *x * mul + carry;
            *x = t % 10;
            carry = t / 10;
        }
        if carry > 0 {
            d.push(carry);
        }
    }
    let digits: String = d.iter().rev().map(|&x| char::from(b'0' + x)).collect();
    if k >= 0 {
        digits
    } else {
        format!("{digits}e{k}")
    }
}

#[test]
fn atof_midpoints() {
    // Exact halfway points between adjacent doubles (and strings just off them), which need
    // every digit to round right.
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    for i in 0..3000 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let bits = if i % 3 == 0 {
            x % (1 << 60)
        } else {
            x & 0x7fef_ffff_ffff_ffff
        };
        let v = f64::from_bits(bits);
        let (m, e) = if bits >> 52 == 0 {
            (bits & ((1 << 52) - 1), -1074)
        } else {
            (
                (bits & ((1 << 52) - 1)) | (1 << 52),
                (bits >> 52) as i32 - 1075,
            )
        };
        let mid = exact_decimal(2 * m + 1, e - 1);
        check_atof(mid.as_bytes());
        check_atof(format!("-{mid}").as_bytes());
        let (mant, exp) = mid.split_once('e').unwrap_or((&mid, "0"));
        for tail in ["1", "0", "00001", "x"] {
            check_atof(format!("{mant}{tail}e{exp}").as_bytes());
        }
        let cut = &mant[..mant.len().min(40)];
        check_atof(
            format!(
                "{cut}e{}",
                exp.parse::<i64>().unwrap() + (mant.len() - cut.len()) as i64
            )
            .as_bytes(),
        );
        check_atof(format!("{v:e}").as_bytes());
        check_atof(format!("{v:.17e}").as_bytes());
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(100_000))]

    #[test]
    fn g9_random_bits(bits in any::<u64>()) {
        check_g9(f64::from_bits(bits));
    }

    #[test]
    fn g9_random_moderate(mant in any::<u64>(), exp in 950u64..1200, neg in any::<bool>()) {
        // Exponents around the exact range (about 1e-22 .. 1e53).
        let bits = (u64::from(neg) << 63) | (exp << 52) | (mant & ((1 << 52) - 1));
        check_g9(f64::from_bits(bits));
    }

    #[test]
    fn g9_random_short_decimals(d in 0u64..100_000_000_000, k in -40i32..40) {
        // Values near few-digit decimals: where rounding lands on 9s and 0s.
        let v: f64 = format!("{d}e{k}").parse().unwrap();
        check_g9(v);
        check_g9(v.next_up());
        check_g9(v.next_down());
    }

    #[test]
    fn atof_random_strings(
        s in "[ \t\n\x0b\x0c\r]{0,2}[+-]?[0-9]{0,25}(\\.[0-9]{0,25})?([eE][+-]?[0-9]{0,4})?[0-9a-zA-Z.+\\- ]{0,3}"
    ) {
        check_atof(s.as_bytes());
    }

    #[test]
    fn atof_random_long(
        s in "[+-]?0{0,30}[0-9]{0,400}(\\.[0-9]{0,400})?([eE][+-]?[0-9]{1,3})?"
    ) {
        check_atof(s.as_bytes());
    }

    #[test]
    fn atof_random_roundtrip(bits in any::<u64>(), prec in 0usize..20) {
        let v = f64::from_bits(bits);
        check_atof(format!("{v:e}").as_bytes());
        check_atof(format!("{v:.prec$e}").as_bytes());
        check_atof(format!("{v}").as_bytes());
        check_atof(cfmt::g9(v).as_bytes());
    }

    #[test]
    fn atof_random_bytes(s in proptest::collection::vec(
        proptest::sample::select(b" \t+-.0123456789eExXpPinfatyINFATY()\x0b".to_vec()), 0..24)
    ) {
        check_atof(&s);
    }
}

#[test]
fn g9_negative_whole_numbers() {
    // Whole numbers below 10^9 take a path of their own, with their sign.
    let mut v: Vec<f64> = (0..2000).map(f64::from).collect();
    v.extend((0..30).map(|k| f64::from(1u32 << k)));
    v.extend([999_999_999.0, 100_000_000.0, 99_999_999.0, 1e9]);
    for x in v {
        check_g9(-x);
    }
}
