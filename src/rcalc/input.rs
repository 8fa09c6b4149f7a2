//! rcalc's input: records from text or binary streams, and their columns (rcalc.c
//! `getinputrec`, `chanvalue`, `l_in`).

use super::{INBSIZ, Stop};
use crate::calc::Fatal;
use crate::cfmt;
use crate::env::Env;
use std::io::BufRead;

/// Columns remembered per record (rcalc.c `MAXCOL`).
const MAXCOL: usize = 32;

/// C `isspace` in the C locale.
pub fn isspace(c: u8) -> bool {
    matches!(c, b' ' | b'\t' | b'\n' | b'\r' | 0x0b | 0x0c)
}

/// A byte stream with C's `fgets`, `fread` and `getc`.
pub struct Input<'a> {
    r: &'a mut dyn BufRead,
    /// The descriptor under the stream, if reading it may wait (a pipe, a terminal).
    fd: Option<i32>,
    /// Bytes the stream holds that were seen and not yet taken (`None` after a `read`, which
    /// does not say).
    held: Option<usize>,
}

impl<'a> Input<'a> {
    /// A stream that never makes its reader wait (a file, bytes in memory).
    pub fn new(r: &'a mut dyn BufRead) -> Input<'a> {
        Input {
            r,
            fd: None,
            held: Some(0),
        }
    }

    /// A stream over descriptor `fd`, which may make its reader wait.
    pub fn waiting_on(r: &'a mut dyn BufRead, fd: i32) -> Input<'a> {
        Input {
            fd: Some(fd),
            ..Input::new(r)
        }
    }

    /// Whether the next text read would wait for bytes that have not come yet: nothing
    /// held, nothing ready on the descriptor. (After binary reads it cannot tell: `false`.)
    pub fn would_wait(&self) -> bool {
        self.held == Some(0) && self.fd.is_some_and(|fd| !ready(fd))
    }

    /// `fgets(buf, INBSIZ, fp)`: up to `INBSIZ - 1` bytes, through the first newline, written
    /// over the start of `buf` and ended with a NUL; the length, or `None` at the end.
    pub fn fgets(&mut self, buf: &mut [u8]) -> std::io::Result<Option<usize>> {
        let mut len = 0;
        loop {
            let avail = match self.r.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            };
            if avail.is_empty() {
                if len > 0 {
                    buf[len] = 0;
                }
                return Ok((len > 0).then_some(len));
            }
            let room = INBSIZ - 1 - len;
            let look = &avail[..avail.len().min(room)];
            let take = look
                .iter()
                .position(|&b| b == b'\n')
                .map_or(look.len(), |i| i + 1);
            let done = len + take == INBSIZ - 1 || avail[take - 1] == b'\n';
            buf[len..len + take].copy_from_slice(&avail[..take]);
            len += take;
            self.held = Some(avail.len() - take);
            self.r.consume(take);
            if done {
                buf[len] = 0;
                return Ok(Some(len));
            }
        }
    }

    /// Reads exactly `buf.len()` bytes; `false` at the end of the stream (a partial record is
    /// dropped, as `fread` of whole items drops it).
    pub fn read_full(&mut self, buf: &mut [u8]) -> std::io::Result<bool> {
        self.held = None;
        let mut got = 0;
        while got < buf.len() {
            match self.r.read(&mut buf[got..]) {
                Ok(0) => return Ok(false),
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(true)
    }

    /// Reads until `buf` is full or the stream ends; how many bytes it read.
    pub fn read_upto(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.held = None;
        let mut got = 0;
        while got < buf.len() {
            match self.r.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(got)
    }

    /// `getc`: the next byte, or -1 at the end.
    pub fn getc(&mut self) -> std::io::Result<i32> {
        loop {
            match self.r.fill_buf() {
                Ok([]) => return Ok(-1),
                Ok(b) => {
                    let c = i32::from(b[0]);
                    self.held = Some(b.len() - 1);
                    self.r.consume(1);
                    return Ok(c);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
    }
}

/// Whether descriptor `fd` has bytes (or its end, or an error) to read now.
#[cfg(unix)]
fn ready(fd: i32) -> bool {
    #[repr(C)]
    struct PollFd {
        fd: i32,
        events: i16,
        revents: i16,
    }
    unsafe extern "C" {
        fn poll(fds: *mut PollFd, nfds: std::ffi::c_ulong, timeout: i32) -> i32;
    }
    const POLLIN: i16 = 1;
    let mut p = PollFd {
        fd,
        events: POLLIN,
        revents: 0,
    };
    // SAFETY: one valid `pollfd`, no wait. A failure says ready: the read will tell.
    unsafe { poll(&raw mut p, 1, 0) != 0 }
}

#[cfg(not(unix))]
fn ready(_fd: i32) -> bool {
    true
}

/// The current record and how to read its columns: rcalc's `Env`.
#[derive(Debug)]
pub struct RecordEnv {
    pub noinput: bool,
    /// An `-i` format is in use (then `$N` is an error).
    pub has_inpfmt: bool,
    /// `a`, `d`, `D`, `f` or `F`.
    pub itype: u8,
    pub nbicols: usize,
    pub sepchar: u8,
    pub blnkeq: bool,
    /// rcalc.c's `inpbuf`: one buffer for every record, overwritten in place and never
    /// cleared (what a short write leaves behind is still there, as in C).
    buf: Vec<u8>,
    /// Where each field's scan starts in the current text (see `field_start`).
    starts: Vec<usize>,
    /// Where the current text ends (its NUL), once looked for.
    text_len: Option<usize>,
    colval: [f64; MAXCOL],
    colflg: u64,
}

impl Default for RecordEnv {
    fn default() -> RecordEnv {
        RecordEnv {
            noinput: false,
            has_inpfmt: false,
            itype: b'a',
            nbicols: 0,
            sepchar: b'\t',
            blnkeq: true,
            buf: vec![0; INBSIZ + 16],
            starts: Vec::new(),
            text_len: None,
            colval: [0.0; MAXCOL],
            colflg: 0,
        }
    }
}

impl RecordEnv {
    /// Reads the next record; `false` at the end (rcalc.c `getinputrec`).
    pub fn read_record(&mut self, inp: &mut Input<'_>) -> Result<bool, Stop> {
        match self.itype {
            b'd' | b'D' | b'f' | b'F' => {
                let size = if matches!(self.itype, b'd' | b'D') {
                    8
                } else {
                    4
                };
                let rec = &mut self.buf[..size * self.nbicols];
                if !inp.read_full(rec)? {
                    return Ok(false);
                }
                if matches!(self.itype, b'D' | b'F') {
                    rec.chunks_mut(size).for_each(<[u8]>::reverse);
                }
                Ok(true)
            }
            _ => {
                let got = inp.fgets(&mut self.buf)?.is_some();
                if got {
                    self.starts.clear();
                    self.text_len = None;
                }
                Ok(got)
            }
        }
    }

    /// Writes `text` and its NUL over the start of the record buffer, as `fgets` does, and as
    /// rcalc's format reader leaves each field's text there (so constants folded while a
    /// format is read see it as the record).
    pub fn set_text(&mut self, text: &[u8]) {
        let n = text.len().min(INBSIZ - 1);
        self.buf[..n].copy_from_slice(&text[..n]);
        self.buf[n] = 0;
        self.starts.clear();
        self.text_len = None;
    }

    /// A new record: forget the columns read so far.
    pub fn new_record(&mut self) {
        self.colflg = 0;
    }

    fn split_blanks(&self) -> bool {
        self.blnkeq && isspace(self.sepchar)
    }

    /// `in(0)`: the number of fields of the record.
    pub fn field_count(&self) -> f64 {
        if self.noinput || self.has_inpfmt {
            return 0.0;
        }
        if self.nbicols > 0 {
            #[allow(clippy::cast_precision_loss)]
            return self.nbicols as f64;
        }
        let b = &self.buf;
        let (mut cp, mut n) = (0usize, 0u32);
        while cp < b.len() && b[cp] != 0 {
            if self.split_blanks() {
                while cp < b.len() && isspace(b[cp]) {
                    cp += 1;
                }
                n += u32::from(cp < b.len() && b[cp] != 0);
                while cp < b.len() && b[cp] != 0 && !isspace(b[cp]) {
                    cp += 1;
                }
            } else {
                n += u32::from(b[cp] != b'\n');
                while cp < b.len() && b[cp] != 0 {
                    cp += 1;
                    if b[cp - 1] == self.sepchar {
                        break;
                    }
                }
            }
        }
        f64::from(n)
    }

    /// Where rcalc.c's scan for column `idx + 1` stands after skipping `idx` fields, and
    /// where the record's text ends; the positions are kept for the rest of the record.
    fn field_start(&mut self, idx: usize) -> (usize, usize) {
        let end = self.text_end();
        if self.starts.is_empty() {
            self.starts.push(0);
        }
        let blanks = self.split_blanks();
        while self.starts.len() <= idx {
            let cp = self.starts[self.starts.len() - 1];
            let next = next_field(&self.buf[..end], cp, blanks, self.sepchar);
            self.starts.push(next);
        }
        (self.starts[idx], end)
    }

    /// Where the record's text ends (its NUL).
    fn text_end(&mut self) -> usize {
        match self.text_len {
            Some(e) => e,
            None => {
                let e = self
                    .buf
                    .iter()
                    .position(|&c| c == 0)
                    .unwrap_or(self.buf.len());
                self.text_len = Some(e);
                e
            }
        }
    }

    /// Columns `$1..$n` of the record just read (`n` = `cols.len()`), each pushed onto its
    /// column: the values [`RecordEnv::column`] gives one at a time, in one pass over a text
    /// record.
    pub fn push_columns(&mut self, cols: &mut [Vec<f64>]) -> Result<(), Fatal> {
        if self.nbicols > 0 || self.noinput || self.has_inpfmt {
            for (k, c) in cols.iter_mut().enumerate() {
                c.push(self.column(i32::try_from(k + 1).unwrap_or(i32::MAX))?);
            }
            return Ok(());
        }
        let end = self.text_end();
        let blanks = self.split_blanks();
        let mut start = 0;
        for (k, c) in cols.iter_mut().enumerate() {
            if k > 0 {
                start = next_field(&self.buf[..end], start, blanks, self.sepchar);
            }
            let mut cp = start;
            while cp < end && isspace(self.buf[cp]) {
                cp += 1;
            }
            c.push(cfmt::atof_terminated(&self.buf[cp..]));
        }
        Ok(())
    }

    /// The value of column `n` (rcalc.c `chanvalue`).
    fn column(&mut self, n: i32) -> Result<f64, Fatal> {
        if self.noinput || self.has_inpfmt {
            return Err(Fatal::runtime("no column input"));
        }
        let Some(idx) = usize::try_from(n).ok().filter(|&k| k >= 1).map(|k| k - 1) else {
            return Err(Fatal::runtime("illegal channel number"));
        };
        if self.nbicols > 0 {
            if idx >= self.nbicols {
                return Ok(0.0);
            }
            // Before the first record the buffer is empty: C's static buffer reads as zeros.
            return Ok(if matches!(self.itype, b'd' | b'D') {
                let b = self
                    .buf
                    .get(idx * 8..idx * 8 + 8)
                    .and_then(|b| b.try_into().ok())
                    .unwrap_or([0; 8]);
                f64::from_ne_bytes(b)
            } else {
                let b = self
                    .buf
                    .get(idx * 4..idx * 4 + 4)
                    .and_then(|b| b.try_into().ok())
                    .unwrap_or([0; 4]);
                f64::from(f32::from_ne_bytes(b))
            });
        }
        if idx < MAXCOL && self.colflg & (1 << idx) != 0 {
            return Ok(self.colval[idx]);
        }
        let (mut cp, end) = self.field_start(idx);
        while cp < end && isspace(self.buf[cp]) {
            cp += 1;
        }
        let v = cfmt::atof_terminated(&self.buf[cp..]);
        if idx < MAXCOL {
            self.colflg |= 1 << idx;
            self.colval[idx] = v;
        }
        Ok(v)
    }
}

/// Where the field after the one starting at `cp` starts (rcalc.c `getinputrec`'s split): past
/// blanks and a word, or past the next separator.
fn next_field(b: &[u8], mut cp: usize, blanks: bool, sepchar: u8) -> usize {
    if blanks {
        while cp < b.len() && isspace(b[cp]) {
            cp += 1;
        }
        while cp < b.len() && !isspace(b[cp]) {
            cp += 1;
        }
    } else {
        while cp < b.len() {
            cp += 1;
            if b[cp - 1] == sepchar {
                break;
            }
        }
    }
    cp
}

impl Env for RecordEnv {
    fn channel(&mut self, n: i32) -> Result<f64, Fatal> {
        self.column(n)
    }

    fn as_any(&mut self) -> &mut dyn std::any::Any {
        self
    }
}
