//! C's number formatting and parsing, from the C library itself, so output and input are the
//! bytes Radiance's tools print and read (`%.9g` with `-0`, `inf`, `-nan`; `atof` with hex
//! floats, `inf`, `nan` and prefixes).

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
    // SAFETY: `buf` is writable for its 32 bytes; "%.9g" of a double needs at most 16.
    let n = unsafe { snprintf(buf.as_mut_ptr().cast(), buf.len(), c"%.9g".as_ptr(), v) };
    let n = usize::try_from(n).unwrap_or(0).min(buf.len() - 1);
    &buf[..n]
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
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    let take = bytes[..end].iter().take(512).copied().collect::<Vec<u8>>();
    let Ok(c) = CString::new(take) else {
        return 0.0;
    };
    // SAFETY: `c` is NUL-terminated; a null end pointer is allowed.
    unsafe { strtod(c.as_ptr(), std::ptr::null_mut()) }
}

/// C `atof` on bytes that contain a NUL (where the C string ends), without copying.
pub fn atof_terminated(bytes: &[u8]) -> f64 {
    if !bytes.contains(&0) {
        return atof(bytes);
    }
    // SAFETY: `bytes` holds a NUL, so strtod stops inside the slice; a null end pointer is fine.
    unsafe { strtod(bytes.as_ptr().cast(), std::ptr::null_mut()) }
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
