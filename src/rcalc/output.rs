//! Writing records: text with rcalc's separators and `%.9g`, binary in the `-o` types.

use super::*;

/// rcalc.c `chanset`.
/// Output channel `n` of a record: as text (`otype` `a`, fields separated by `sep`) or binary.
pub(super) fn put_value(
    out: &mut dyn Write,
    colpos: &mut i32,
    (otype, sep): (u8, u8),
    n: i32,
    v: f64,
) -> std::io::Result<()> {
    if otype == b'a' {
        put_text(out, colpos, sep, n, v)
    } else {
        put_binary(out, colpos, otype, n, v)
    }
}

pub(super) fn put_text(
    out: &mut dyn Write,
    colpos: &mut i32,
    sep: u8,
    n: i32,
    v: f64,
) -> std::io::Result<()> {
    if *colpos == 0 {
        *colpos = 1;
    }
    while *colpos < n {
        out.write_all(&[sep])?;
        *colpos += 1;
    }
    let mut buf = [0u8; 32];
    out.write_all(cfmt::g9_bytes(v, &mut buf))
}

/// The records `rows` of a batch's outputs, as `putout` writes them.
pub(super) fn format_rows(
    out: &mut Vec<u8>,
    (otype, sep): (u8, u8),
    chans: &[i32],
    outs: &[Vec<f64>],
    rows: std::ops::Range<usize>,
) {
    if otype == b'a' {
        // Text, as `put_text` writes it, straight into the buffer.
        for row in rows {
            let mut colpos = 0i32;
            for (&n, col) in chans.iter().zip(outs) {
                colpos = colpos.max(1);
                while colpos < n {
                    out.push(sep);
                    colpos += 1;
                }
                // Formatted in place at the end of the buffer (no copy, and no read of bytes
                // just written in pieces), then cut to its length.
                let at = out.len();
                out.resize(at + 32, 0);
                let buf: &mut [u8; 32] = (&mut out[at..at + 32])
                    .try_into()
                    .expect("32 bytes were just added");
                let len = cfmt::g9_bytes(col[row], buf).len();
                out.truncate(at + len);
            }
            if colpos != 0 {
                out.push(b'\n');
            }
        }
        return;
    }
    // Binary: the fields `put_binary` pads with zeros before each channel, then one loop
    // per type.
    let mut colpos = 0i32;
    let gaps: Vec<usize> = chans
        .iter()
        .map(|&n| {
            let mut gap = 0;
            loop {
                colpos += 1;
                if colpos >= n {
                    break gap;
                }
                gap += 1;
            }
        })
        .collect();
    #[allow(clippy::cast_possible_truncation)]
    match otype {
        b'd' => binary_rows(out, &gaps, outs, rows, f64::to_ne_bytes),
        b'D' => binary_rows(out, &gaps, outs, rows, |v| {
            v.to_bits().swap_bytes().to_ne_bytes()
        }),
        b'f' => binary_rows(out, &gaps, outs, rows, |v| (v as f32).to_ne_bytes()),
        _ => binary_rows(out, &gaps, outs, rows, |v| {
            (v as f32).to_bits().swap_bytes().to_ne_bytes()
        }),
    }
}

/// Binary records, as [`put_binary`] writes them: `gaps[k]` zero fields before output `k`.
pub(super) fn binary_rows<const N: usize>(
    out: &mut Vec<u8>,
    gaps: &[usize],
    outs: &[Vec<f64>],
    rows: std::ops::Range<usize>,
    bytes: impl Fn(f64) -> [u8; N],
) {
    let size = (gaps.iter().sum::<usize>() + gaps.len()) * N;
    let start = out.len();
    out.resize(start + rows.len() * size, 0);
    // One output at a time, into its place in every record (the gaps stay zero).
    let mut at = 0;
    for (&gap, col) in gaps.iter().zip(outs) {
        at += gap * N;
        for (rec, &v) in out[start..].chunks_exact_mut(size).zip(&col[rows.clone()]) {
            rec[at..at + N].copy_from_slice(&bytes(v));
        }
        at += N;
    }
}

/// rcalc.c `bchanset`.
pub(super) fn put_binary(
    out: &mut dyn Write,
    colpos: &mut i32,
    otype: u8,
    n: i32,
    v: f64,
) -> std::io::Result<()> {
    let wide = matches!(otype, b'd' | b'D');
    loop {
        *colpos += 1;
        if *colpos >= n {
            break;
        }
        out.write_all(if wide { &[0u8; 8][..] } else { &[0u8; 4][..] })?;
    }
    #[allow(clippy::cast_possible_truncation)]
    let f = v as f32;
    match otype {
        b'd' => out.write_all(&v.to_ne_bytes()),
        b'D' => out.write_all(&v.to_bits().swap_bytes().to_ne_bytes()),
        b'f' => out.write_all(&f.to_ne_bytes()),
        _ => out.write_all(&f.to_bits().swap_bytes().to_ne_bytes()),
    }
}
