//! rcalc's record formats (`-i`, `-o`, `-p`, `-P`, `-s`): rcalc.c `readfmt`, `readfield`,
//! `getrec`, `getfield`, `putrec` and the lookahead buffer, ported as they are.

use super::input::{Input, isspace};
use super::{INBSIZ, Rcalc, Stop};
use crate::ir::NodeId;
use crate::syntax::ast::DefKind;
use crate::syntax::diag;
use crate::util::cfmt;
use std::io::Write;

const EOF: i32 = -1;
const RMAXWORD: usize = 127;

/// A field of an input format.
#[derive(Debug, Clone)]
pub enum Field {
    Lit(Vec<u8>),
    Str(usize),
    Num(String),
}

/// An input field with its width (the length of its token in the format).
#[derive(Debug, Clone)]
pub struct InField {
    pub kind: Field,
    pub width: usize,
}

/// A field of an output format, with its width (the length of its `${...}` token).
#[derive(Debug, Clone)]
pub enum OutKind {
    Lit(Vec<u8>),
    Str(usize),
    Num(NodeId),
}

#[derive(Debug, Clone)]
pub struct OutField {
    pub kind: OutKind,
    pub width: usize,
}

/// String variables `$(name)`, with their `-s` presets.
#[derive(Debug, Clone, Default)]
pub struct StrVars {
    vars: Vec<StrVar>,
}

#[derive(Debug, Clone)]
struct StrVar {
    name: String,
    val: Option<Vec<u8>>,
    preset: Option<Vec<u8>>,
}

impl StrVars {
    fn get(&mut self, name: &str) -> usize {
        if let Some(i) = self.vars.iter().position(|v| v.name == name) {
            return i;
        }
        self.vars.push(StrVar {
            name: name.to_owned(),
            val: None,
            preset: None,
        });
        self.vars.len() - 1
    }

    /// `-s name=value` (ignored without `=`).
    pub fn preset(&mut self, eqn: &str) {
        let Some((name, val)) = eqn.split_once('=') else {
            return;
        };
        let i = self.get(name);
        self.vars[i].val = Some(val.as_bytes().to_vec());
        self.vars[i].preset = Some(val.as_bytes().to_vec());
    }
}

/// The circular lookahead buffer of rcalc.c (`ipb`).
#[derive(Debug)]
pub struct Lookahead {
    buf: Vec<u8>,
    beg: Option<usize>,
    pos: usize,
    end: usize,
    chr: i32,
}

impl Default for Lookahead {
    fn default() -> Lookahead {
        Lookahead {
            buf: vec![0; INBSIZ],
            beg: Some(0),
            pos: INBSIZ - 1,
            end: 0,
            chr: 0,
        }
    }
}

enum Raw {
    Lit,
    Str,
    Num,
}

/// rcalc.c `readfield`: the next field of a format, its kind, width and text.
fn read_field(src: &[u8], pos: &mut usize) -> Option<(Raw, usize, Vec<u8>)> {
    let mut kind: Option<Raw> = None;
    let mut width = 0usize;
    let mut text = Vec::new();
    while text.len() < INBSIZ - 1 && *pos < src.len() {
        let c = src[*pos];
        width += 1;
        match kind {
            None => {
                if c == b'$' {
                    *pos += 1;
                    width += 1;
                    match src.get(*pos) {
                        Some(b'{') => {
                            kind = Some(Raw::Num);
                            *pos += 1;
                            continue;
                        }
                        Some(b'(') => {
                            kind = Some(Raw::Str);
                            *pos += 1;
                            continue;
                        }
                        Some(b'$') => width -= 1,
                        _ => return Some((Raw::Lit, usize::MAX, Vec::new())),
                    }
                }
                kind = Some(Raw::Lit);
                text.push(src[*pos]);
                *pos += 1;
            }
            Some(Raw::Lit) => {
                if c == b'$' {
                    width -= 1;
                    break;
                }
                text.push(c);
                *pos += 1;
            }
            Some(Raw::Num | Raw::Str) => {
                let close = if matches!(kind, Some(Raw::Num)) {
                    b'}'
                } else {
                    b')'
                };
                *pos += 1;
                if c == close {
                    break;
                }
                if !isspace(c) {
                    text.push(c);
                }
            }
        }
    }
    kind.map(|k| (k, width, text))
}

impl Rcalc {
    fn isblnk(&self, c: i32) -> bool {
        let Ok(b) = u8::try_from(c) else { return false };
        if self.igneol {
            isspace(b)
        } else {
            b == b' ' || b == b'\t'
        }
    }

    /// rcalc.c `readfmt`: an inline format (it has a `$`) or a format file.
    pub(super) fn read_format(&mut self, spec: &str, output: bool) -> Result<(), Stop> {
        let text: Vec<u8> = if spec.contains('$') {
            spec.as_bytes().to_vec()
        } else {
            let data =
                std::fs::read(spec).map_err(|_| Stop::Fatal(format!("{spec}: cannot open")))?;
            if data.is_empty() {
                return Err(Stop::Fatal(format!("{spec}: empty file")));
            }
            if data.len() >= INBSIZ - 3 {
                return Err(Stop::Fatal(format!("{spec}: format too long")));
            }
            data
        };
        let newline = [b'\n'];
        let mut src: &[u8] = &text;
        let mut pos = 0usize;
        let mut ins = Vec::new();
        let mut outs = Vec::new();
        while let Some((kind, width, body)) = read_field(src, &mut pos) {
            if width == usize::MAX {
                return Err(Stop::Fatal("format error".into()));
            }
            // rcalc.c reads each field into its record buffer.
            self.env.set_text(&body);
            let name = String::from_utf8_lossy(&body).into_owned();
            match (kind, output) {
                (Raw::Lit, false) => ins.push(InField {
                    kind: Field::Lit(body),
                    width,
                }),
                (Raw::Lit, true) => outs.push(OutField {
                    kind: OutKind::Lit(body),
                    width,
                }),
                (Raw::Str, false) => ins.push(InField {
                    kind: Field::Str(self.svars.get(&name)),
                    width,
                }),
                (Raw::Str, true) => outs.push(OutField {
                    kind: OutKind::Str(self.svars.get(&name)),
                    width,
                }),
                (Raw::Num, false) => ins.push(InField {
                    kind: Field::Num(name),
                    width,
                }),
                (Raw::Num, true) => {
                    let node =
                        self.calc
                            .compile_expr(&name, &mut self.env)
                            .map_err(|f| match f.at {
                                Some((None, off)) => {
                                    Stop::Fatal(diag::radiance_syntax(None, &name, off, &f.message))
                                }
                                _ => self.fatal(f),
                            })?;
                    outs.push(OutField {
                        kind: OutKind::Num(node),
                        width,
                    });
                }
            }
            if !self.igneol && pos >= src.len() && pos > 0 && src[pos - 1] != b'\n' {
                src = &newline;
                pos = 0;
            }
        }
        if output {
            self.outfmt = Some(outs);
        } else {
            self.inpfmt = Some(ins);
            self.env.has_inpfmt = true;
        }
        Ok(())
    }

    /// rcalc.c `nbsynch`: drop leading blanks of an input format's first literal.
    pub(super) fn nbsynch(&mut self) {
        let igneol = self.igneol;
        let blank = |c: u8| {
            if igneol {
                isspace(c)
            } else {
                c == b' ' || c == b'\t'
            }
        };
        let Some(fmt) = self.inpfmt.as_mut() else {
            return;
        };
        let Some(InField {
            kind: Field::Lit(first),
            ..
        }) = fmt.first_mut()
        else {
            return;
        };
        let n = first.iter().take_while(|&&c| blank(c)).count();
        first.drain(..n);
        if first.is_empty() {
            fmt.remove(0);
        }
    }

    pub(super) fn init_input(&mut self, inp: &mut Input<'_>) {
        self.ipb = Lookahead::default();
        let _ = self.scaninp(inp);
    }

    fn scaninp(&mut self, inp: &mut Input<'_>) -> std::io::Result<()> {
        let b = &mut self.ipb;
        if b.chr == EOF {
            return Ok(());
        }
        b.pos = (b.pos + 1) % INBSIZ;
        if b.pos == b.end {
            b.chr = inp.getc()?;
            if let Ok(c) = u8::try_from(b.chr) {
                b.buf[b.end] = c;
                b.end = (b.end + 1) % INBSIZ;
                if Some(b.end) == b.beg {
                    b.beg = None;
                }
            }
        } else {
            b.chr = i32::from(b.buf[b.pos]);
        }
        Ok(())
    }

    fn skipinp(&mut self, inp: &mut Input<'_>, out: &mut dyn Write) -> Result<(), Stop> {
        let b = &mut self.ipb;
        let beg = b.beg.unwrap_or(b.end);
        b.pos = beg;
        b.chr = i32::from(b.buf[beg]);
        if self.passive != 0 {
            out.write_all(&[b.buf[beg]])?;
        }
        self.ipb.beg = Some((beg + 1) % INBSIZ);
        Ok(self.scaninp(inp)?)
    }

    /// rcalc.c `advinp`.
    pub(super) fn advinp(&mut self, skip: bool, out: &mut dyn Write) -> Result<(), Stop> {
        if !skip || self.passive >= 0 {
            self.ipb.beg = Some(self.ipb.pos);
            return Ok(());
        }
        if self.ipb.beg.is_none() {
            self.calc.warn("buffer overflow");
            out.write_all(b"\n*** MISSING DATA ***\n")?;
            self.ipb.beg = Some(self.ipb.end);
        }
        let mut beg = self.ipb.beg.unwrap_or(self.ipb.end);
        while beg != self.ipb.pos {
            out.write_all(&[self.ipb.buf[beg]])?;
            beg = (beg + 1) % INBSIZ;
        }
        self.ipb.beg = Some(beg);
        Ok(())
    }

    fn clearrec(&mut self) {
        let fields = self.inpfmt.clone().unwrap_or_default();
        for f in &fields {
            match &f.kind {
                Field::Num(name) => self.calc.dremove(name),
                Field::Str(i) => {
                    let v = &mut self.svars.vars[*i];
                    v.val.clone_from(&v.preset);
                }
                Field::Lit(_) => {}
            }
        }
    }

    /// rcalc.c `getrec`: the next record that matches the input format.
    pub(super) fn getrec(
        &mut self,
        inp: &mut Input<'_>,
        out: &mut dyn Write,
    ) -> Result<bool, Stop> {
        let fields = self.inpfmt.clone().unwrap_or_default();
        while self.ipb.chr != EOF {
            if self.env.blnkeq {
                while self.isblnk(self.ipb.chr) {
                    self.skipinp(inp, out)?;
                }
                if self.ipb.chr == EOF {
                    return Ok(false);
                }
            }
            let eatline = !self.igneol && self.ipb.chr != i32::from(b'\n');
            self.clearrec();
            let mut all = true;
            for (k, f) in fields.iter().enumerate() {
                if !self.getfield(f, fields.get(k + 1), inp)? {
                    all = false;
                    break;
                }
            }
            if all {
                return Ok(true);
            }
            self.skipinp(inp, out)?;
            if eatline {
                while self.ipb.chr != i32::from(b'\n') {
                    if self.ipb.chr == EOF {
                        return Ok(false);
                    }
                    self.skipinp(inp, out)?;
                }
                self.skipinp(inp, out)?;
            }
        }
        Ok(false)
    }

    fn delimiter(next: Option<&InField>) -> i32 {
        match next.map(|n| &n.kind) {
            Some(Field::Lit(l)) => l.first().map_or(0, |&c| i32::from(c)),
            _ => EOF,
        }
    }

    fn in_word(&self, delim: i32, len: usize, width: usize) -> bool {
        if self.env.blnkeq && delim != EOF {
            if self.isblnk(delim) {
                !self.isblnk(self.ipb.chr)
            } else {
                self.ipb.chr != delim
            }
        } else {
            len < width
        }
    }

    /// rcalc.c `getfield`.
    fn getfield(
        &mut self,
        f: &InField,
        next: Option<&InField>,
        inp: &mut Input<'_>,
    ) -> Result<bool, Stop> {
        let width = f.width;
        match &f.kind {
            Field::Lit(lit) => {
                let mut k = 0;
                while k < lit.len() {
                    let c = i32::from(lit[k]);
                    if self.env.blnkeq && self.isblnk(c) {
                        if !self.isblnk(self.ipb.chr) {
                            return Ok(false);
                        }
                        while k < lit.len() && self.isblnk(i32::from(lit[k])) {
                            k += 1;
                        }
                        loop {
                            self.scaninp(inp)?;
                            if !self.isblnk(self.ipb.chr) {
                                break;
                            }
                        }
                    } else if c == self.ipb.chr {
                        k += 1;
                        self.scaninp(inp)?;
                    } else {
                        return Ok(false);
                    }
                }
            }
            Field::Str(i) => {
                let delim = Self::delimiter(next);
                let mut word = Vec::new();
                loop {
                    let chr = self.ipb.chr;
                    let inword = chr != EOF
                        && chr != i32::from(b'\n')
                        && self.in_word(delim, word.len(), width);
                    if inword {
                        word.push(u8::try_from(chr).unwrap_or(0));
                        self.scaninp(inp)?;
                    }
                    if !inword || word.len() >= RMAXWORD {
                        break;
                    }
                }
                let v = &mut self.svars.vars[*i];
                match &v.val {
                    None => v.val = Some(word),
                    Some(old) if *old != word => return Ok(false),
                    Some(_) => {}
                }
            }
            Field::Num(name) => {
                let delim = Self::delimiter(next);
                let mut word = Vec::new();
                let mut start: Option<usize> = None;
                loop {
                    let chr = self.ipb.chr;
                    let numch = u8::try_from(chr)
                        .is_ok_and(|c| c.is_ascii_digit() || b"-.+eE".contains(&c));
                    let inword = ((start.is_none() && self.isblnk(chr)) || numch)
                        && self.in_word(delim, word.len(), width);
                    if inword {
                        if start.is_none() && !self.isblnk(chr) {
                            start = Some(word.len());
                        }
                        word.push(u8::try_from(chr).unwrap_or(0));
                        self.scaninp(inp)?;
                    }
                    if !inword || word.len() >= RMAXWORD {
                        break;
                    }
                }
                let d = start.map_or(0.0, |s| cfmt::atof(&word[s..]));
                if self.calc.vardefined(name).is_none() {
                    self.calc.varset(name, DefKind::Var, d);
                } else {
                    let have = self
                        .calc
                        .var_value(name, &mut self.env)
                        .map_err(|e| self.fatal(e))?;
                    let rel = (have - d) / if d == 0.0 { 1.0 } else { d };
                    if !(-0.001..=0.001).contains(&rel) {
                        return Ok(false);
                    }
                }
            }
        }
        Ok(true)
    }

    /// rcalc.c `putrec`: one record through the output format.
    pub(super) fn putrec(&mut self, out: &mut dyn Write) -> Result<(), Stop> {
        let fields = self.outfmt.clone().unwrap_or_default();
        let mut adlast = false;
        for (k, f) in fields.iter().enumerate() {
            let adnext = self.env.blnkeq
                && fields.get(k + 1).is_some_and(
                    |n| !matches!(&n.kind, OutKind::Lit(l) if l.first() == Some(&b' ')),
                );
            match &f.kind {
                OutKind::Lit(l) => {
                    out.write_all(l)?;
                    adlast = l
                        .get(f.width.saturating_sub(1))
                        .or(l.last())
                        .is_some_and(|&c| c != b' ');
                }
                OutKind::Str(i) => {
                    let v = &self.svars.vars[*i];
                    let Some(val) = v.val.clone() else {
                        return Err(Stop::Fatal(format!("{}: undefined string", v.name)));
                    };
                    let pad = f.width.saturating_sub(val.len());
                    if adlast {
                        out.write_all(&val)?;
                    }
                    if !(adlast && adnext) {
                        out.write_all(&vec![b' '; pad])?;
                    }
                    if !adlast {
                        out.write_all(&val)?;
                    }
                    adlast = true;
                }
                OutKind::Num(node) => {
                    let n = f.width;
                    let dv = self
                        .calc
                        .eval_top(*node, &mut self.env)
                        .map_err(|e| self.fatal(e))?;
                    let av = dv.abs();
                    let mut typ = if n <= 9 {
                        "g".to_owned()
                    } else {
                        format!(".{}e", n - 5)
                    };
                    if av < 2_147_483_648.0 {
                        let iv = f64::from(crate::calc::library::c_int(av + 0.5));
                        if iv != 0.0 && (av - iv).abs() <= av * 1e-14 {
                            typ = ".0f".to_owned();
                        }
                    }
                    let fmt = if adlast && adnext {
                        format!("%{typ}")
                    } else if adlast {
                        format!("%-{n}{typ}")
                    } else {
                        format!("%{n}{typ}")
                    };
                    out.write_all(cfmt::format_str(&fmt, dv).as_bytes())?;
                    adlast = true;
                }
            }
        }
        Ok(())
    }
}
