//! C's number formatting and parsing, byte for byte what glibc gives, so output and input are
//! the bytes Radiance's tools print and read (`%.9g` with `-0`, `inf`, `-nan`; `atof` with hex
//! floats, `inf`, `nan` and prefixes).
//!
//! The hot cases are done here in Rust and are exact by construction: [`g9_bytes`] rounds with
//! exact integer arithmetic (ties to even, as glibc does in the default rounding mode) and lays
//! the digits out as `%g` does; [`atof`] scans the decimal form itself and converts it either
//! with Clinger's exact fast path or with Rust's correctly rounded `str::parse`, equal to
//! glibc's correctly rounded `strtod`. The rare forms (hex floats, `inf`, `nan`, any other
//! `printf` format) go to the C library itself.

use std::cmp::Ordering;
use std::ffi::{CStr, CString, c_char, c_int};

unsafe extern "C" {
    fn snprintf(buf: *mut c_char, n: usize, fmt: *const c_char, ...) -> c_int;
    fn strtod(s: *const c_char, end: *mut *mut c_char) -> f64;
}

/// `printf(fmt, v)` for a format with exactly one double conversion (`%.9g`, `%-12.7e`, ...).
pub fn format(fmt: &CStr, v: f64) -> String {
    let mut buf = vec![0u8; 64];
    loop {
        // SAFETY: `buf` is writable for `buf.len()` bytes and `fmt` is a NUL-terminated format
        // with one double conversion, which is what we pass.
        let n = unsafe { snprintf(buf.as_mut_ptr().cast(), buf.len(), fmt.as_ptr(), v) };
        let Ok(n) = usize::try_from(n) else {
            return String::new();
        };
        if n < buf.len() {
            buf.truncate(n);
            return String::from_utf8_lossy(&buf).into_owned();
        }
        buf.resize(n + 1, 0);
    }
}

/// `printf("%.9g", v)`: rcalc's default output.
pub fn g9(v: f64) -> String {
    let mut buf = [0u8; 32];
    String::from_utf8_lossy(g9_bytes(v, &mut buf)).into_owned()
}

/// `printf("%.9g", v)` into a buffer on the stack, without allocating.
pub fn g9_bytes(v: f64, buf: &mut [u8; 32]) -> &[u8] {
    let neg = v.is_sign_negative();
    let a = v.abs();
    let (digits, exp) = if a == 0.0 {
        (0, 0)
    } else if a.is_nan() {
        return spell(neg, b"nan", buf);
    } else if a.is_infinite() {
        return spell(neg, b"inf", buf);
    } else if let Some(i) = small_integer(a) {
        // An integer of up to 9 digits prints as itself (rcalc's counts, indices, angles).
        return integer(neg, i, buf);
    } else if let Some(de) = digits9_exact(a) {
        de
    } else if let Some(de) = digits9_rust(a) {
        de
    } else {
        return g9_bytes_libc(v, buf);
    };
    layout(neg, digits, exp, buf)
}

/// `printf("%.9g", v)` from the C library itself (the reference [`g9_bytes`] equals).
pub fn g9_bytes_libc(v: f64, buf: &mut [u8; 32]) -> &[u8] {
    // SAFETY: `buf` is writable for its 32 bytes; "%.9g" of a double needs at most 16.
    let n = unsafe { snprintf(buf.as_mut_ptr().cast(), buf.len(), c"%.9g".as_ptr(), v) };
    let n = usize::try_from(n).unwrap_or(0).min(buf.len() - 1);
    &buf[..n]
}

/// Non-negative `a` as a `u32` if it is an integer below 10^9.
#[inline]
fn small_integer(a: f64) -> Option<u32> {
    // `as` saturates (and sends NaN to 0); the round trip keeps only the exact conversions.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let i = a as u32;
    (a < 1e9 && f64::from(i) == a).then_some(i)
}

/// `i` (below 10^9) in decimal, with a '-' in front if `neg`.
fn integer(neg: bool, mut i: u32, buf: &mut [u8; 32]) -> &[u8] {
    let mut digs = [0u8; 10];
    let mut at = digs.len();
    loop {
        at -= 1;
        digs[at] = b'0' + (i % 10) as u8;
        i /= 10;
        if i == 0 {
            break;
        }
    }
    let s = usize::from(neg);
    buf[0] = b'-';
    let n = digs.len() - at;
    buf[s..s + n].copy_from_slice(&digs[at..]);
    &buf[..s + n]
}

/// `word` with a '-' in front if `neg`: glibc's `inf`, `-inf`, `nan`, `-nan`.
fn spell<'a>(neg: bool, word: &[u8], buf: &'a mut [u8; 32]) -> &'a [u8] {
    let n = usize::from(neg);
    buf[0] = b'-';
    buf[n..n + word.len()].copy_from_slice(word);
    &buf[..n + word.len()]
}

/// `10^i` for every power that fits a `u128`.
const POW10: [u128; 39] = {
    let mut t = [1u128; 39];
    let mut i = 1;
    while i < t.len() {
        t[i] = t[i - 1] * 10;
        i += 1;
    }
    t
};

/// `10^i` for the powers a double holds exactly (Clinger's fast path).
const POW10_F64: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// The 9 significant decimal digits of finite positive `a`, rounded to nearest with ties to
/// even from its exact value: `(d, x)` with `10^8 <= d < 10^9` and `a ≈ d * 10^(x - 8)`, `x`
/// being the exponent `%e` prints (after rounding). `None` when the exact arithmetic does not
/// fit a `u128`: subnormals, and roughly `a < 1e-14` or `a >= 2^128`.
///
/// Every value whose 10th significant digit is an exact tie (a 10-digit decimal ending in 5)
/// lies in the range this handles, so the values left to other code have no ties and any
/// correctly rounding formatter gives them glibc's digits (`x` is the exact exponent of `a`,
/// `k` below is `x` or `x - 1`, `p = 8 - k`; `m` is odd after trailing zero bits go):
/// * `a = m / 2^s` with `s > 0` has exactly `s` fractional decimal digits, the last a 5; a
///   tie `a = D * 10^(x - 9)` then needs `x - 9 = -s`, so `D = a * 10^s = m * 5^s < 10^10`,
///   `s <= 14`, `x <= 8` (hence `p >= 0`), and `m * 10^p <= m * 10^(9 - x) = m * 10^s` is
///   below `2^53 * 10^14 < 2^100`, shifted right by `s`.
/// * `a = m * 2^e` with `e >= 0` is an integer; below `10^9` it has no tie, and a tie
///   `a = D * 10^j` with `j >= 0` needs `5^j` to divide `m < 2^53`, so `j <= 22`,
///   `a < 10^32 < 2^107` and `k <= 31`: `m << e` and the divisor `10^(k - 8) <= 10^23` (or the
///   multiplier `10^p`, when `a * 10^p < 10^10`) fit.
fn digits9_exact(a: f64) -> Option<(u32, i32)> {
    let bits = a.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    if biased == 0 {
        return None;
    }
    let mut m = (bits & ((1 << 52) - 1)) | (1 << 52);
    let mut e = biased - 1075;
    let tz = m.trailing_zeros();
    m >>= tz;
    e += tz.cast_signed(); // below 64
    // 2^e2 <= a < 2^(e2 + 1), so k = floor(e2 * log10(2)) has 10^k <= a < 10^(k + 2).
    let e2 = biased - 1023;
    let k = (e2 * 78_913) >> 18;
    // x = a * 10^p lies in [10^8, 10^10); find floor(x) = q and how x - q compares with 1/2
    // (`half`) and with 0 (`exact`).
    let p = 8 - k;
    let m = u128::from(m);
    let (q, half, exact) = if p >= 0 {
        let num = m.checked_mul(*POW10.get(p.unsigned_abs() as usize)?)?;
        if e >= 0 {
            if num.leading_zeros() <= e.unsigned_abs() {
                return None;
            }
            (num << e, Ordering::Less, true)
        } else {
            let s = e.unsigned_abs();
            if s >= 128 {
                return None;
            }
            let rem = num & ((1u128 << s) - 1);
            (num >> s, rem.cmp(&(1u128 << (s - 1))), rem == 0)
        }
    } else {
        let mut num = m;
        let mut den = *POW10.get(p.unsigned_abs() as usize)?;
        if e >= 0 {
            if num.leading_zeros() <= e.unsigned_abs() {
                return None;
            }
            num <<= e;
        } else {
            if den.leading_zeros() <= e.unsigned_abs() {
                return None;
            }
            den <<= -e;
        }
        let (q, rem) = match (u64::try_from(num), u64::try_from(den)) {
            (Ok(n), Ok(d)) => (u128::from(n / d), u128::from(n % d)),
            _ => (num / den, num % den),
        };
        (q, rem.cmp(&(den - rem)), rem == 0)
    };
    let q = u64::try_from(q).ok()?;
    let (mut d, mut x, up) = if q >= 1_000_000_000 {
        // 10 digits: the 10th and the rest decide.
        let (d, last) = (u32::try_from(q / 10).ok()?, q % 10);
        let up = last > 5 || (last == 5 && (!exact || d % 2 == 1));
        (d, k + 1, up)
    } else {
        let up = match half {
            Ordering::Greater => true,
            Ordering::Equal => q % 2 == 1,
            Ordering::Less => false,
        };
        (u32::try_from(q).ok()?, k, up)
    };
    if up {
        d += 1;
        if d == 1_000_000_000 {
            d = 100_000_000;
            x += 1;
        }
    }
    debug_assert!((100_000_000..1_000_000_000).contains(&d));
    Some((d, x))
}

/// [`digits9_exact`]'s result from Rust's exact (and correctly rounding) `{:.8e}`, for the
/// values it leaves, none of which is a tie.
fn digits9_rust(a: f64) -> Option<(u32, i32)> {
    use std::io::Write;
    let mut tmp = [0u8; 32];
    let mut w = &mut tmp[..];
    write!(w, "{a:.8e}").ok()?;
    let n = 32 - w.len();
    // "d.dddddddde<exp>"
    let s = &tmp[..n];
    if n < 12 || s[1] != b'.' || s[10] != b'e' {
        return None;
    }
    let mut d = u32::from(s[0] - b'0');
    for &c in &s[2..10] {
        d = d * 10 + u32::from(c - b'0');
    }
    let x = std::str::from_utf8(&s[11..]).ok()?.parse::<i32>().ok()?;
    Some((d, x))
}

/// The two-digit pairs "00" to "99".
#[allow(clippy::cast_possible_truncation)] // `i < 100`: each quotient and remainder is a digit
const PAIRS: [u8; 200] = {
    let mut t = [0u8; 200];
    let mut i = 0;
    while i < 100 {
        t[2 * i] = b'0' + (i / 10) as u8;
        t[2 * i + 1] = b'0' + (i % 10) as u8;
        i += 1;
    }
    t
};

/// The 8 decimal digits of `r` (below 10^8), one per byte, the first in the lowest byte
/// (as in memory), as numbers 0-9 (add `0x30` to each byte for ASCII): two lanes of 4 digits,
/// each split into 2 + 2, then 1 + 1, by multiplications that divide exactly in range.
fn digits8(r: u32) -> u64 {
    let x = u64::from(r / 10_000) | (u64::from(r % 10_000) << 32);
    // Per 32-bit lane v < 10^4: v / 100 = (v * 10486) >> 20.
    let h = ((x * 10_486) >> 20) & 0x0000_007f_0000_007f;
    let x = h | ((x - h * 100) << 16);
    // Per 16-bit lane v < 100: v / 10 = (v * 103) >> 10.
    let t = ((x * 103) >> 10) & 0x000f_000f_000f_000f;
    t | ((x - t * 10) << 8)
}

/// `%.9g`'s layout of `±d * 10^(x - 8)` (`d` = 0 for zero): `%f` when `-4 <= x < 9`, else
/// `%e` with a signed exponent of at least two digits; trailing zeros and '.' dropped.
/// (Copies are of fixed sizes, into the slack of `buf`, and then cut to length.)
fn layout(neg: bool, d: u32, x: i32, buf: &mut [u8; 32]) -> &[u8] {
    let s = usize::from(neg);
    buf[0] = b'-';
    if d == 0 {
        buf[s] = b'0';
        return &buf[..s + 1];
    }
    // Digits 2 to 9, one per byte of a word (the first in the lowest), computed in registers
    // (bytes stored one by one and read back as a word would stall the load); trailing zero
    // digits are its leading zero bytes.
    let tail = digits8(d % 100_000_000);
    let n = 9 - (tail.leading_zeros() / 8) as usize;
    // The 9 digits, then '0's, as 16 bytes.
    let digs = u128::from(b'0' + (d / 100_000_000) as u8)
        | (u128::from(tail | 0x3030_3030_3030_3030) << 8)
        | (0x0030_3030_3030_3030_u128 << 72);
    let bytes = digs.to_le_bytes();
    if (0..9).contains(&x) {
        let int = x.unsigned_abs() as usize + 1;
        buf[s..s + 16].copy_from_slice(&bytes);
        if n <= int {
            return &buf[..s + int];
        }
        buf[s + int] = b'.';
        // The low 8 bytes: dropping the rest is the point.
        #[allow(clippy::cast_possible_truncation)]
        let frac = (digs >> (8 * int)) as u64;
        buf[s + int + 1..s + int + 9].copy_from_slice(&frac.to_le_bytes());
        &buf[..s + n + 1]
    } else if (-4..0).contains(&x) {
        // "0." and -x - 1 zeros.
        let z = x.unsigned_abs() as usize;
        buf[s..s + 8].copy_from_slice(b"0.000000");
        buf[s + 1 + z..s + 17 + z].copy_from_slice(&bytes);
        &buf[..s + 1 + z + n]
    } else {
        buf[s] = bytes[0];
        let mut len = s + 1;
        if n > 1 {
            buf[len] = b'.';
            buf[len + 1..len + 9].copy_from_slice(&(tail | 0x3030_3030_3030_3030).to_le_bytes());
            len += n;
        }
        buf[len] = b'e';
        buf[len + 1] = if x < 0 { b'-' } else { b'+' };
        len += 2;
        let mut ax = x.unsigned_abs() as usize;
        if ax >= 100 {
            // |x| <= 324: one digit.
            #[allow(clippy::cast_possible_truncation)]
            let hundreds = (ax / 100) as u8;
            buf[len] = b'0' + hundreds;
            ax %= 100;
            len += 1;
        }
        buf[len..len + 2].copy_from_slice(&PAIRS[2 * ax..2 * ax + 2]);
        &buf[..len + 2]
    }
}

/// `printf` with a format built at run time (rcalc `-o` fields).
pub fn format_str(fmt: &str, v: f64) -> String {
    match CString::new(fmt) {
        Ok(f) => format(&f, v),
        Err(_) => String::new(),
    }
}

/// C `atof` on the start of `bytes` (stops at the first byte that cannot continue a number,
/// and at a NUL); leading whitespace is skipped, junk reads as 0.
pub fn atof(bytes: &[u8]) -> f64 {
    match atof_decimal(bytes) {
        Some(v) => v,
        None => atof_libc(bytes),
    }
}

/// C `atof` on bytes that contain a NUL (where the C string ends), without copying.
pub fn atof_terminated(bytes: &[u8]) -> f64 {
    if let Some(v) = atof_decimal(bytes) {
        return v;
    }
    if !bytes.contains(&0) {
        return atof_libc(bytes);
    }
    // SAFETY: `bytes` holds a NUL, so strtod stops inside the slice; a null end pointer is fine.
    unsafe { strtod(bytes.as_ptr().cast(), std::ptr::null_mut()) }
}

/// glibc `strtod(s, NULL)` itself on the C string at the start of `bytes` (up to a NUL or
/// the end, at most 512 bytes).
pub fn atof_libc(bytes: &[u8]) -> f64 {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    let take = bytes[..end].iter().take(512).copied().collect::<Vec<u8>>();
    let Ok(c) = CString::new(take) else {
        return 0.0;
    };
    // SAFETY: `c` is NUL-terminated; a null end pointer is allowed.
    unsafe { strtod(c.as_ptr(), std::ptr::null_mut()) }
}

/// C `isspace` in the "C" locale.
fn is_c_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | 0x0b | 0x0c | b'\r')
}

/// `strtod(s, NULL)` for the decimal form, the end of `bytes` acting as a NUL: C white space,
/// a sign, digits with an optional '.' and fraction (at least one digit in all), and an
/// exponent only if it has digits. `None` for what glibc would read as a hex float, `inf`,
/// `infinity`, `nan` or `nan(...)`, which are left to glibc.
fn atof_decimal(s: &[u8]) -> Option<f64> {
    let mut i = 0;
    while i < s.len() && is_c_space(s[i]) {
        i += 1;
    }
    let start = i;
    let neg = match s.get(i) {
        Some(b'-') => {
            i += 1;
            true
        }
        Some(b'+') => {
            i += 1;
            false
        }
        _ => false,
    };
    match s.get(i) {
        Some(b'0') if matches!(s.get(i + 1), Some(b'x' | b'X')) => return None,
        Some(b'i' | b'I' | b'n' | b'N') => return None,
        _ => {}
    }
    // The significant digits (up to 19 of them, exact in a u64) and the power of ten they
    // are scaled by; `many` if more non-zero digits followed.
    let mut mant = 0u64;
    let mut nd = 0u32;
    let mut many = false;
    let mut exp10 = 0i64;
    let mut any = false;
    let mut digit = |c: u8, frac: bool| {
        any = true;
        if nd < 19 {
            mant = mant * 10 + u64::from(c - b'0');
            if mant != 0 {
                nd += 1;
            }
            if frac {
                exp10 -= 1;
            }
        } else {
            many |= c != b'0';
            if !frac {
                exp10 += 1;
            }
        }
    };
    while let Some(&c) = s.get(i).filter(|c| c.is_ascii_digit()) {
        digit(c, false);
        i += 1;
    }
    if s.get(i) == Some(&b'.') {
        i += 1;
        while let Some(&c) = s.get(i).filter(|c| c.is_ascii_digit()) {
            digit(c, true);
            i += 1;
        }
    }
    if !any {
        // No conversion: glibc returns +0.
        return Some(0.0);
    }
    if let Some(b'e' | b'E') = s.get(i) {
        let mut j = i + 1;
        let eneg = match s.get(j) {
            Some(b'-') => {
                j += 1;
                true
            }
            Some(b'+') => {
                j += 1;
                false
            }
            _ => false,
        };
        if s.get(j).is_some_and(u8::is_ascii_digit) {
            let mut ev = 0i64;
            while let Some(&c) = s.get(j).filter(|c| c.is_ascii_digit()) {
                ev = (ev * 10 + i64::from(c - b'0')).min(1 << 40);
                j += 1;
            }
            exp10 += if eneg { -ev } else { ev };
            i = j;
        }
    }
    if mant == 0 {
        // All digits zero (`many` stays false): ±0 whatever the exponent.
        return Some(if neg { -0.0 } else { 0.0 });
    }
    if !many && mant <= 1 << 53 && (-22..=22).contains(&exp10) {
        // Clinger: both operands are exact doubles, so the one IEEE operation rounds the exact
        // value correctly.
        #[allow(clippy::cast_precision_loss)] // mant <= 2^53: exact
        let m = mant as f64;
        let p = POW10_F64[usize::try_from(exp10.unsigned_abs()).ok()?];
        let v = if exp10 < 0 { m / p } else { m * p };
        return Some(if neg { -v } else { v });
    }
    // The scanned prefix is ASCII in Rust's float grammar, so this parse succeeds.
    std::str::from_utf8(&s[start..i]).ok()?.parse::<f64>().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glibc_spelling() {
        assert_eq!(g9(-0.0), "-0");
        assert_eq!(g9(1.0 / 7.0), "0.142857143");
        assert_eq!(g9(1_234_567_890.0), "1.23456789e+09");
        assert_eq!(g9(0.00001), "1e-05");
        assert_eq!(g9(f64::INFINITY), "inf");
        assert_eq!(g9(-f64::NAN.abs()), "-nan");
        assert_eq!(format(c"%-8.0f", 3.0), "3       ");
    }

    #[test]
    fn c_atof() {
        assert_eq!(atof(b"  0x10"), 16.0);
        assert_eq!(atof(b".5x"), 0.5);
        assert_eq!(atof(b"junk"), 0.0);
        assert!(atof(b"-nan").is_nan());
        assert_eq!(atof(b"inf"), f64::INFINITY);
        assert_eq!(atof(b"1e400"), f64::INFINITY);
    }
}
