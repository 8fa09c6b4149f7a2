//! rcalc's input: records from text or binary streams, and their columns (rcalc.c
//! `getinputrec`, `chanvalue`, `l_in`).

use super::{INBSIZ, Stop};
use crate::calc::Fatal;
use crate::calc::env::Env;
use crate::util::cfmt;
use std::io::BufRead;

/// Columns remembered per record (rcalc.c `MAXCOL`).
const MAXCOL: usize = 32;

/// C `isspace` in the C locale.
pub fn isspace(c: u8) -> bool {
    matches!(c, b' ' | b'\t' | b'\n' | b'\r' | 0x0b | 0x0c)
}

/// What a read of [`Input`] returns where the stream would wait in the middle of a record:
/// the bytes read of it are kept, and the next read starts with them (and waits). The
/// caller writes what it has computed first.
#[derive(Debug)]
pub struct Paused;

impl std::fmt::Display for Paused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the input paused within a record")
    }
}

impl std::error::Error for Paused {}

/// Whether `e` is [`Paused`].
pub fn paused(e: &std::io::Error) -> bool {
    e.get_ref().is_some_and(|e| e.is::<Paused>())
}

/// A byte stream with C's `fgets`, `fread` and `getc`.
pub struct Input<'a> {
    r: &'a mut dyn BufRead,
    /// The descriptor under the stream, if reading it may wait (a pipe, a terminal).
    fd: Option<i32>,
    /// Bytes the stream holds that were seen and not yet taken (`None` after a `read`, which
    /// does not say).
    held: Option<usize>,
    /// The start of a record whose rest had not come when the input paused: read before
    /// the stream.
    part: Vec<u8>,
    /// [`Paused`] was said, and no byte has come since: the next read waits.
    told: bool,
    /// The records of the block being read so far (see [`Input::pauses`]).
    rows: usize,
    /// The stream has ended: it is not read again (a terminal's end of input is said once).
    ended: bool,
}

impl<'a> Input<'a> {
    /// A stream that never makes its reader wait (a file, bytes in memory).
    pub fn new(r: &'a mut dyn BufRead) -> Input<'a> {
        Input {
            r,
            fd: None,
            held: Some(0),
            part: Vec::new(),
            told: false,
            rows: 0,
            ended: false,
        }
    }

    /// A stream over descriptor `fd`, which may make its reader wait (unless it is a regular
    /// file).
    pub fn waiting_on(r: &'a mut dyn BufRead, fd: i32) -> Input<'a> {
        Input {
            fd: may_wait(fd).then_some(fd),
            ..Input::new(r)
        }
    }

    /// Whether the next read would wait for bytes that have not come yet: nothing held,
    /// nothing ready on the descriptor.
    pub fn would_wait(&self) -> bool {
        self.held == Some(0) && self.fd.is_some_and(|fd| !ready(fd, 0))
    }

    /// Whether the input pauses where a block holds `rows` records: the next read would
    /// wait, and, past [`PATIENT_ROWS`] records, more than [`PAUSE_MS`] (a writer that is
    /// only a little behind does not cut a large block short; a few records, such as a
    /// question that waits for its answer, are answered at once).
    pub fn pauses(&self, rows: usize) -> bool {
        let wait = if rows >= PATIENT_ROWS { PAUSE_MS } else { 0 };
        self.held == Some(0) && self.fd.is_some_and(|fd| !ready(fd, wait))
    }

    /// Says how many records the block being read holds so far (for a pause within the
    /// next one: see [`Input::pauses`]).
    pub fn block_rows(&mut self, rows: usize) {
        self.rows = rows;
    }

    /// Where the stream would wait with `got` bytes of a record read (from `buf`): keeps
    /// them and says [`Paused`], once a pause.
    fn pause(&mut self, buf: &[u8], got: usize) -> std::io::Result<()> {
        if got > 0 && !self.told && self.pauses(self.rows) {
            self.part.extend_from_slice(&buf[..got]);
            self.told = true;
            return Err(std::io::Error::other(Paused));
        }
        Ok(())
    }

    /// The bytes kept by a pause, at the start of `buf`; how many.
    fn resume(&mut self, buf: &mut [u8]) -> usize {
        let got = self.part.len().min(buf.len());
        buf[..got].copy_from_slice(&self.part[..got]);
        self.part.drain(..got);
        got
    }

    /// The stream's next bytes (waiting for them), or none at its end.
    fn fill(&mut self) -> std::io::Result<&[u8]> {
        if self.ended {
            return Ok(&[]);
        }
        let n = loop {
            match self.r.fill_buf() {
                Ok(b) => break b.len(),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        };
        if n == 0 {
            self.ended = true;
            return Ok(&[]);
        }
        self.told = false;
        // The bytes just filled, without reading.
        self.r.fill_buf()
    }

    /// `fgets(buf, INBSIZ, fp)`: up to `INBSIZ - 1` bytes, through the first newline, written
    /// over the start of `buf` and ended with a NUL; the length, or `None` at the end.
    /// [`Paused`] where the stream would wait within the line.
    pub fn fgets(&mut self, buf: &mut [u8]) -> std::io::Result<Option<usize>> {
        let mut len = self.resume(buf);
        loop {
            self.pause(buf, len)?;
            let avail = self.fill()?;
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
    /// dropped, as `fread` of whole items drops it). [`Paused`] where the stream would wait
    /// within the record.
    pub fn read_full(&mut self, buf: &mut [u8]) -> std::io::Result<bool> {
        Ok(self.read_records(buf, buf.len())? == buf.len())
    }

    /// Reads records of `rec` bytes until `buf` is full or the stream ends; how many bytes
    /// it read. Where the stream would wait, it stops after the last whole record read (the
    /// bytes past it are kept for the next read), or says [`Paused`] within the first: what
    /// came can be computed before more is waited for.
    pub fn read_records(&mut self, buf: &mut [u8], rec: usize) -> std::io::Result<usize> {
        let mut got = self.resume(buf);
        if self.fd.is_none() {
            // Nothing to wait for: large reads, past the stream's buffer.
            self.held = None;
            while got < buf.len() && !self.ended {
                match self.r.read(&mut buf[got..]) {
                    Ok(0) => self.ended = true,
                    Ok(n) => got += n,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(e),
                }
            }
            return Ok(got);
        }
        while got < buf.len() && !self.ended {
            if got < rec {
                self.pause(buf, got)?;
            } else if self.pauses(got / rec) {
                let whole = got - got % rec;
                self.part.extend_from_slice(&buf[whole..got]);
                return Ok(whole);
            }
            if self.held == Some(0)
                && buf.len() - got >= DIRECT
                && let Some(fd) = self.fd
                && let Some(read) = read_fd(fd, &mut buf[got..])
            {
                // The stream's buffer is empty, and much is wanted: as much as the
                // descriptor has, at once.
                match read {
                    Ok(0) => self.ended = true,
                    Ok(n) => {
                        got += n;
                        self.told = false;
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(e),
                }
                continue;
            }
            let avail = self.fill()?;
            if avail.is_empty() {
                break;
            }
            let take = avail.len().min(buf.len() - got);
            buf[got..got + take].copy_from_slice(&avail[..take]);
            self.held = Some(avail.len() - take);
            self.r.consume(take);
            got += take;
        }
        Ok(got)
    }

    /// `getc`: the next byte, or -1 at the end.
    pub fn getc(&mut self) -> std::io::Result<i32> {
        let b = self.fill()?;
        let Some(&c) = b.first() else {
            return Ok(-1);
        };
        self.held = Some(b.len() - 1);
        self.r.consume(1);
        Ok(i32::from(c))
    }
}

/// The least a binary read takes straight from the descriptor (less goes through the
/// stream's buffer: a record at a time would be a system call each).
const DIRECT: usize = 1 << 14;

/// How long the input may keep the reader of a large block waiting before it
/// [`pauses`](Input::pauses).
const PAUSE_MS: i32 = 1;

/// The records a block holds before a pause is waited out a little (see [`PAUSE_MS`]).
const PATIENT_ROWS: usize = 512;

/// Whether descriptor `fd` has bytes (or its end, or an error) to read now, or within
/// `wait_ms` milliseconds.
#[cfg(unix)]
fn ready(fd: i32, wait_ms: i32) -> bool {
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
    // SAFETY: one valid `pollfd`. A failure says ready: the read will tell.
    unsafe { poll(&raw mut p, 1, wait_ms) != 0 }
}

#[cfg(not(unix))]
fn ready(_fd: i32, _wait_ms: i32) -> bool {
    true
}

/// Whether reading descriptor `fd` may wait: not for a regular file (nor for a descriptor
/// that cannot be looked at, which is read as the stream reads it, to its end).
#[cfg(unix)]
fn may_wait(fd: i32) -> bool {
    use std::os::fd::BorrowedFd;
    // SAFETY: `fd` is open while the stream over it lives, and is borrowed only here.
    let fd = unsafe { BorrowedFd::borrow_raw(fd) };
    fd.try_clone_to_owned()
        .map(std::fs::File::from)
        .and_then(|f| f.metadata())
        .is_ok_and(|m| !m.is_file())
}

/// `read(2)` of descriptor `fd`, under the stream over it (whose buffer is empty).
#[cfg(unix)]
fn read_fd(fd: i32, buf: &mut [u8]) -> Option<std::io::Result<usize>> {
    use std::io::Read;
    use std::os::fd::FromRawFd;
    // SAFETY: `fd` is open while the stream over it lives; the `File` is never dropped, so
    // the descriptor stays the stream's.
    let mut f = std::mem::ManuallyDrop::new(unsafe { std::fs::File::from_raw_fd(fd) });
    Some(f.read(buf))
}

#[cfg(not(unix))]
fn read_fd(_fd: i32, _buf: &mut [u8]) -> Option<std::io::Result<usize>> {
    None
}

#[cfg(not(unix))]
fn may_wait(_fd: i32) -> bool {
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    /// A terminal: each read gives the next piece typed (an empty one is an end of input),
    /// and what is typed after an end of input is read only if the reader reads again.
    struct Terminal(std::collections::VecDeque<&'static [u8]>);

    impl Read for Terminal {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let Some(piece) = self.0.pop_front() else {
                return Ok(0);
            };
            buf[..piece.len()].copy_from_slice(piece);
            Ok(piece.len())
        }
    }

    #[test]
    fn an_end_of_input_is_read_once() {
        let pieces = [&b"1\n2"[..], b"", b"3\n"];
        let mut tty = std::io::BufReader::new(Terminal(pieces.into_iter().collect()));
        let mut inp = Input::new(&mut tty);
        let mut buf = vec![0u8; INBSIZ];
        let mut lines = Vec::new();
        while let Some(n) = inp.fgets(&mut buf).unwrap() {
            lines.push(buf[..n].to_vec());
        }
        assert_eq!(lines, [b"1\n".to_vec(), b"2".to_vec()]);
        assert_eq!(inp.fgets(&mut buf).unwrap(), None);
        assert_eq!(inp.getc().unwrap(), -1);

        let pieces = [&[7u8; 12][..], b"", &[8u8; 8]];
        let mut tty = std::io::BufReader::new(Terminal(pieces.into_iter().collect()));
        let mut inp = Input::new(&mut tty);
        let mut rec = [0u8; 8];
        assert!(inp.read_full(&mut rec).unwrap());
        assert!(!inp.read_full(&mut rec).unwrap());
        assert!(
            !inp.read_full(&mut rec).unwrap(),
            "read past the end of input"
        );
    }
}
