//! A seeded generator of rcalc runs (programs, options and input), the way they are printed
//! for the command line, and the one-step simplifications the minimiser tries. Shared by
//! tests/reference/rcalc_diff.rs (against the real rcalc) and tests/engines/jit_diff.rs (JIT
//! against interpreter).
//!
//! The syntax tree here is *surface* syntax: printing it gives text that both rcalc and
//! radcal parse, and what that text means (precedence, folding) is for them to decide. So
//! `Bin('^', Neg(x), 2)` prints `-x^2`, whatever grouping the tree suggests.
//!
//! What a case may contain (cal-language.md sections in brackets):
//! * numbers in every spelling (`5.`, `.5`, `1E+2`, `007`, `3e400`, `1e-400`), `$N` (also
//!   `$01`, `$ 2`, `$4` past the record, and `$0`/`$` as errors), names with dots, inner and
//!   leading/trailing context marks, 128-character names [1, 3.10];
//! * `+ - * / ^` with unary signs anywhere and extra parentheses, with 0, 1 and -0 operands
//!   put in on purpose for the parse-time rewrites [2.2, 3.3];
//! * variables and `:` constants (self-references, cycles, constants of `$N`, frozen at first
//!   use), forward references, redefinitions, a variable redefined as a function, `cond`,
//!   `recno`, `outno` [3.4, 3.7, 5];
//! * user functions of 1–3 parameters that call earlier ones, parameters that hide globals
//!   and library names, functions that hide library functions, function-valued parameters
//!   (passed on, or given a number or a variable: errors), recursion bounded through `if`,
//!   too few and too many arguments [3.5];
//! * every core library function and rcalc's `in()`, `select` with edge indexes [3.6, 4];
//! * one to three `-e` options, `-n` before or between them, `-od` or text output, `-t,`,
//!   `-id3` input, `-i` input formats and `-o` output formats [5];
//! * blanks, newlines, CRLF and nested comments between any two tokens, and a share of
//!   syntax errors (hand-picked, or one-character edits of a generated statement) [1, 3.8].
//!
//! Most cases (75%) avoid what is fatal, so that most runs get as far as evaluating.

use std::fmt::Write as _;

/// splitmix64: small, fast, and the same on every platform.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// Uniform in `lo..=hi`.
    pub fn range(&mut self, lo: usize, hi: usize) -> usize {
        lo + self.below(hi - lo + 1)
    }

    /// True with probability `p`/100.
    pub fn percent(&mut self, p: u32) -> bool {
        self.below(100) < p as usize
    }

    pub fn pick<'a, T>(&mut self, xs: &'a [T]) -> &'a T {
        &xs[self.below(xs.len())]
    }

    /// An index into `weights`, chosen with those weights (at least one must be non-zero).
    pub fn weighted(&mut self, weights: &[u32]) -> usize {
        let total: u32 = weights.iter().sum();
        let mut r = self.below(total as usize) as u32;
        for (i, &w) in weights.iter().enumerate() {
            if r < w {
                return i;
            }
            r -= w;
        }
        unreachable!("weights sum to {total}")
    }

    /// Like [`Rng::pick`], for `Copy` items, by value.
    pub fn choose<T: Copy>(&mut self, xs: &[T]) -> T {
        *self.pick(xs)
    }

    /// Picks from `(weight, item)` pairs.
    pub fn pick_weighted<T: Copy>(&mut self, xs: &[(u32, T)]) -> T {
        let w: Vec<u32> = xs.iter().map(|x| x.0).collect();
        xs[self.weighted(&w)].1
    }
}

/// The seed of case `index` in the run with seed `seed`: cases are independent of each
/// other, so a failing case can be regenerated alone and threads may take them in any order.
pub fn case_seed(seed: u64, index: usize) -> u64 {
    let mut r = Rng::new(seed ^ (index as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
    r.next_u64()
}

// ------------------------------------------------------------------------------------------
// Syntax

#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    /// A number literal, as written (`5.`, `.5`, `1e-3`).
    Num(String),
    /// `$` followed by this text (`1`, `01`, ` 2`, or empty).
    Col(String),
    /// A name: variable, constant, parameter, or a function name passed as an argument.
    Name(String),
    Call(String, Vec<Expr>),
    Bin(char, Box<Expr>, Box<Expr>),
    Neg(Box<Expr>),
    Pos(Box<Expr>),
    Paren(Box<Expr>),
}

impl Expr {
    fn num(s: &str) -> Expr {
        Expr::Num(s.to_string())
    }

    fn name(s: &str) -> Expr {
        Expr::Name(s.to_string())
    }

    fn call(f: &str, args: Vec<Expr>) -> Expr {
        Expr::Call(f.to_string(), args)
    }

    fn bin(op: char, l: Expr, r: Expr) -> Expr {
        Expr::Bin(op, Box::new(l), Box::new(r))
    }

    /// The text without blanks.
    pub fn to_string_compact(&self) -> String {
        let mut t = Vec::new();
        self.tokens(&mut t);
        t.concat()
    }

    fn tokens(&self, out: &mut Vec<String>) {
        match self {
            Expr::Num(s) | Expr::Name(s) => out.push(s.clone()),
            Expr::Col(s) => out.push(format!("${s}")),
            Expr::Call(f, args) => {
                out.push(f.clone());
                out.push("(".into());
                for (i, a) in args.iter().enumerate() {
                    if i > 0 {
                        out.push(",".into());
                    }
                    a.tokens(out);
                }
                out.push(")".into());
            }
            Expr::Bin(op, l, r) => {
                l.tokens(out);
                out.push(op.to_string());
                r.tokens(out);
            }
            Expr::Neg(e) | Expr::Pos(e) => {
                out.push(
                    if matches!(self, Expr::Neg(_)) {
                        "-"
                    } else {
                        "+"
                    }
                    .into(),
                );
                // Only one sign may precede a primary: `--x` is a syntax error, which is
                // not what this node is for (Raw statements test that).
                let mut inner = Vec::new();
                e.tokens(&mut inner);
                if inner.first().is_some_and(|t| t == "-" || t == "+") {
                    out.push("(".into());
                    out.extend(inner);
                    out.push(")".into());
                } else {
                    out.extend(inner);
                }
            }
            Expr::Paren(e) => {
                out.push("(".into());
                e.tokens(out);
                out.push(")".into());
            }
        }
    }

    /// Every node in pre-order, as a path of child indices.
    fn paths(&self, prefix: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
        out.push(prefix.clone());
        for (i, c) in self.children().into_iter().enumerate() {
            prefix.push(i);
            c.paths(prefix, out);
            prefix.pop();
        }
    }

    fn children(&self) -> Vec<&Expr> {
        match self {
            Expr::Num(_) | Expr::Col(_) | Expr::Name(_) => vec![],
            Expr::Call(_, args) => args.iter().collect(),
            Expr::Bin(_, l, r) => vec![l, r],
            Expr::Neg(e) | Expr::Pos(e) | Expr::Paren(e) => vec![e],
        }
    }

    fn child_mut(&mut self, i: usize) -> &mut Expr {
        match self {
            Expr::Call(_, args) => &mut args[i],
            Expr::Bin(_, l, r) => {
                if i == 0 {
                    l
                } else {
                    r
                }
            }
            Expr::Neg(e) | Expr::Pos(e) | Expr::Paren(e) => e,
            _ => unreachable!("leaf has no children"),
        }
    }

    fn at(&self, path: &[usize]) -> &Expr {
        match path.split_first() {
            None => self,
            Some((&i, rest)) => self.children()[i].at(rest),
        }
    }

    fn at_mut(&mut self, path: &[usize]) -> &mut Expr {
        match path.split_first() {
            None => self,
            Some((&i, rest)) => self.child_mut(i).at_mut(rest),
        }
    }

    /// Simpler expressions to put in this node's place.
    fn simpler(&self) -> Vec<Expr> {
        let mut v: Vec<Expr> = Vec::new();
        match self {
            Expr::Num(s) => {
                for n in ["0", "1", "2"] {
                    if s != n && (s.len() > 1 || n < s.as_str()) {
                        v.push(Expr::num(n));
                    }
                }
                return v;
            }
            Expr::Col(s) => {
                if s != "1" {
                    v.push(Expr::Col("1".into()));
                }
            }
            Expr::Name(_) => {}
            Expr::Call(f, args) => {
                v.extend(args.iter().cloned());
                if args.len() > 1 {
                    let mut shorter = args.clone();
                    shorter.pop();
                    v.push(Expr::Call(f.clone(), shorter));
                    for i in 0..args.len() - 1 {
                        let mut fewer = args.clone();
                        fewer.remove(i);
                        v.push(Expr::Call(f.clone(), fewer));
                    }
                }
            }
            Expr::Bin(_, l, r) => {
                v.push((**l).clone());
                v.push((**r).clone());
            }
            Expr::Neg(e) | Expr::Pos(e) | Expr::Paren(e) => v.push((**e).clone()),
        }
        v.push(Expr::num("0"));
        v.push(Expr::num("1"));
        v
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum Stmt {
    /// `name = body`, `name : body`, or `name(params) = body`.
    Def {
        name: String,
        params: Vec<String>,
        op: char,
        body: Expr,
    },
    /// `$n = body`.
    Chan { n: String, body: Expr },
    /// Text used as it is (syntax errors, odd lexemes).
    Raw(String),
}

impl Stmt {
    fn tokens(&self) -> Vec<String> {
        let mut t = Vec::new();
        match self {
            Stmt::Def {
                name,
                params,
                op,
                body,
            } => {
                t.push(name.clone());
                if !params.is_empty() {
                    t.push("(".into());
                    for (i, p) in params.iter().enumerate() {
                        if i > 0 {
                            t.push(",".into());
                        }
                        t.push(p.clone());
                    }
                    t.push(")".into());
                }
                t.push(op.to_string());
                body.tokens(&mut t);
            }
            Stmt::Chan { n, body } => {
                t.push(format!("${n}"));
                t.push("=".into());
                body.tokens(&mut t);
            }
            Stmt::Raw(s) => t.push(s.clone()),
        }
        t
    }

    fn body(&self) -> Option<&Expr> {
        match self {
            Stmt::Def { body, .. } | Stmt::Chan { body, .. } => Some(body),
            Stmt::Raw(_) => None,
        }
    }

    fn body_mut(&mut self) -> Option<&mut Expr> {
        match self {
            Stmt::Def { body, .. } | Stmt::Chan { body, .. } => Some(body),
            Stmt::Raw(_) => None,
        }
    }
}

/// One command-line item, in order.
#[derive(Clone, Debug, PartialEq)]
pub enum Opt {
    /// `-e` with these statements.
    E(Vec<Stmt>),
    /// `-n`: no input, no folding from here on.
    N,
    /// `-o` with an inline output format.
    O(Vec<OField>),
}

/// One item of an output format.
#[derive(Clone, Debug, PartialEq)]
pub enum OField {
    /// Literal text (`$` is written `$$`).
    Lit(String),
    /// `${expr}`, with blanks around the expression (they count in the field width).
    Num {
        expr: Expr,
        left: usize,
        right: usize,
    },
}

fn render_format(fields: &[OField]) -> String {
    let mut s = String::new();
    for f in fields {
        match f {
            OField::Lit(t) => s.push_str(&t.replace('$', "$$")),
            OField::Num { expr, left, right } => {
                s.push_str("${");
                s.push_str(&" ".repeat(*left));
                s.push_str(&expr.to_string_compact());
                s.push_str(&" ".repeat(*right));
                s.push('}');
            }
        }
    }
    s
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Out {
    /// `-od`: compared double by double.
    Binary,
    /// Default `%.9g` text: compared byte for byte.
    Text,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// Text records, fields joined by `sep`.
    Text {
        records: Vec<Vec<String>>,
        sep: char,
    },
    /// `-id3` records of doubles.
    Binary(Vec<[f64; 3]>),
    /// `-i` with input format `TEMPLATES[template]`, and lines to match against it.
    Format { template: usize, lines: Vec<FLine> },
}

/// A line of input for an input format.
#[derive(Clone, Debug, PartialEq)]
pub enum FLine {
    /// The template with these field texts put in.
    Rec(Vec<String>),
    /// Something else.
    Junk(String),
}

/// Input formats, and the variables their numeric fields set.
pub const TEMPLATES: &[(&str, &[&str])] = &[
    ("${a} ${b}", &["a", "b"]),
    ("a=${a} b=${b}", &["a", "b"]),
    ("${a},${b};", &["a", "b"]),
    ("$(s) ${a}", &["a"]),
    ("${a} ${a} ${b}", &["a", "b"]),
    ("x${a}", &["a"]),
];

/// For each `${...}` (true) or `$(...)` (false) field of a format, in order.
fn format_fields(t: &str) -> Vec<bool> {
    let b = t.as_bytes();
    let mut v = Vec::new();
    for i in 0..b.len().saturating_sub(1) {
        if b[i] == b'$' {
            match b[i + 1] {
                b'{' => v.push(true),
                b'(' => v.push(false),
                _ => {}
            }
        }
    }
    v
}

/// The template with each field replaced by the next value.
fn fill_template(t: &str, values: &[String]) -> String {
    let mut out = String::new();
    let mut k = 0;
    let mut rest = t;
    while let Some(i) = rest.find('$') {
        out.push_str(&rest[..i]);
        let close = if rest[i + 1..].starts_with('{') {
            '}'
        } else {
            ')'
        };
        let end = rest[i..].find(close).map_or(rest.len(), |e| i + e + 1);
        out.push_str(values.get(k).map_or("", String::as_str));
        k += 1;
        rest = &rest[end..];
    }
    out.push_str(rest);
    out
}

/// How whitespace and comments are put between tokens.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    Compact,
    Spaced,
    /// Random blanks, newlines, CRLF and (nested) comments, from this seed.
    Noisy(u64),
}

/// One rcalc run.
#[derive(Clone, Debug, PartialEq)]
pub struct Case {
    pub opts: Vec<Opt>,
    pub out: Out,
    /// `-t,`: comma as the separator (text output only).
    pub comma: bool,
    pub input: Input,
    pub layout: Layout,
}

impl Case {
    pub fn noinput(&self) -> bool {
        self.opts.contains(&Opt::N)
    }

    /// The rcalc arguments (without radcal's `--ieee`).
    pub fn args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if self.out == Out::Binary {
            a.push("-od".to_string());
        }
        if self.comma {
            a.push("-t,".to_string());
        }
        match &self.input {
            Input::Binary(_) => a.push("-id3".to_string()),
            Input::Format { template, .. } => {
                a.push("-i".to_string());
                a.push(TEMPLATES[*template].0.to_string());
            }
            Input::Text { .. } => {}
        }
        let mut lay = match self.layout {
            Layout::Noisy(s) => Some(Rng::new(s)),
            _ => None,
        };
        for o in &self.opts {
            match o {
                Opt::N => a.push("-n".into()),
                Opt::O(fields) => {
                    a.push("-o".into());
                    a.push(render_format(fields));
                }
                Opt::E(stmts) => {
                    a.push("-e".into());
                    a.push(render(stmts, self.layout, lay.as_mut()));
                }
            }
        }
        a
    }

    /// What goes to stdin.
    pub fn stdin(&self) -> Vec<u8> {
        if self.noinput() {
            return Vec::new();
        }
        match &self.input {
            Input::Text { records, sep } => {
                let mut s = String::new();
                for r in records {
                    s.push_str(&r.join(&sep.to_string()));
                    s.push('\n');
                }
                s.into_bytes()
            }
            Input::Binary(recs) => recs
                .iter()
                .flat_map(|r| r.iter().flat_map(|v| v.to_le_bytes()))
                .collect(),
            Input::Format { template, lines } => {
                let mut s = String::new();
                for l in lines {
                    match l {
                        FLine::Rec(v) => s.push_str(&fill_template(TEMPLATES[*template].0, v)),
                        FLine::Junk(j) => s.push_str(j),
                    }
                    s.push('\n');
                }
                s.into_bytes()
            }
        }
    }

    /// The run as a shell command line (for reports).
    pub fn shell(&self, tool: &str) -> String {
        let mut s = String::new();
        if !self.noinput() {
            match &self.input {
                Input::Text { .. } | Input::Format { .. } => {
                    let text = String::from_utf8_lossy(&self.stdin()).into_owned();
                    let _ = write!(s, "printf '{}' | ", c_escape(&text));
                }
                Input::Binary(recs) => {
                    let vals: Vec<String> = recs
                        .iter()
                        .flat_map(|r| r.iter().map(|v| format!("{v:?}")))
                        .collect();
                    let _ = write!(s, "(doubles: {}) | ", vals.join(" "));
                }
            }
        }
        s.push_str(tool);
        for a in self.args() {
            s.push(' ');
            s.push_str(&shell_quote(&a));
        }
        s
    }
}

fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-_.,/=".contains(&b))
    {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', "'\\''"))
}

fn c_escape(s: &str) -> String {
    s.replace('\\', "\\\\")
        .replace('\n', "\\n")
        .replace('\t', "\\t")
        .replace('\r', "\\r")
        .replace('%', "%%")
}

/// The text of one `-e` argument.
fn render(stmts: &[Stmt], layout: Layout, rng: Option<&mut Rng>) -> String {
    let mut rng = rng;
    let mut s = String::new();
    for (k, st) in stmts.iter().enumerate() {
        if k > 0 {
            s.push(';');
            if let Some(r) = rng.as_deref_mut() {
                if r.percent(10) {
                    s.push(';');
                }
                if r.percent(30) {
                    s.push('\n');
                }
            } else if layout == Layout::Spaced {
                s.push(' ');
            }
        }
        for (i, t) in st.tokens().iter().enumerate() {
            if i > 0 {
                match (layout, rng.as_deref_mut()) {
                    (Layout::Spaced, _) => s.push(' '),
                    (Layout::Noisy(_), Some(r)) => s.push_str(r.pick_weighted(&[
                        (60, ""),
                        (14, " "),
                        (5, "\n"),
                        (4, "\t"),
                        (3, "  "),
                        (5, "{c}"),
                        (3, "{a{b}c}"),
                        (3, "\r\n"),
                        (3, " { x = 1; } "),
                    ])),
                    _ => {}
                }
            }
            s.push_str(t);
        }
    }
    if let Some(r) = rng
        && r.percent(30)
    {
        s.push(';');
    }
    s
}

// ------------------------------------------------------------------------------------------
// Generation

const LIB1: &[&str] = &[
    "floor", "ceil", "sqrt", "exp", "log", "log10", "sin", "cos", "tan", "asin", "acos", "atan",
    "rand",
];

/// Library names a user function may hide. None of them is used by the guards that keep
/// recursion finite (`if`, `min`, `max`, `floor`).
const HIDEABLE: &[&str] = &["sqrt", "cos", "tan", "exp", "log10", "atan"];

const NUMS: &[(u32, &str)] = &[
    (14, "0"),
    (14, "1"),
    (9, "2"),
    (5, "3"),
    (4, "0.5"),
    (3, ".5"),
    (3, "5."),
    (4, "0.1"),
    (3, "1e-3"),
    (3, "2.5"),
    (3, "10"),
    (2, "1E+2"),
    (1, "007"),
    (1, "1.e2"),
    (2, ".25"),
    (2, "4"),
    (2, "100"),
    (2, "0.0"),
    (2, "7"),
    (1, "1e300"),
    (1, "3e400"),
    (1, "1e-400"),
    (2, "0.3"),
    (1, "1.5e1"),
    (1, "1e-5"),
    (1, "123456789"),
    (1, "1234567890"),
    (1, "0.7"),
    (1, "3.14159"),
];

const FIELDS: &[(u32, &str)] = &[
    (12, "0"),
    (4, "-0"),
    (10, "1"),
    (6, "-1"),
    (7, "2"),
    (6, "0.5"),
    (3, "-0.5"),
    (5, "3"),
    (2, "1e300"),
    (1, "-1e300"),
    (1, "1e-300"),
    (1, "inf"),
    (1, "-inf"),
    (1, "nan"),
    (1, "-nan"),
    (3, "10"),
    (3, "0.1"),
    (3, "7"),
    (2, "-3.25"),
    (1, "0x10"),
    (2, "4"),
    (1, ".5x"),
    (1, "junk"),
    (2, "1.5"),
    (2, "2.5"),
    (1, "5e-324"),
];

const DOUBLES: &[f64] = &[
    0.0,
    -0.0,
    1.0,
    -1.0,
    2.0,
    0.5,
    3.0,
    0.1,
    1e300,
    -1e300,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NAN,
    2.5,
    7.0,
    5e-324,
    1.5,
];

/// The 128-character names of rule §7.23: two names that differ only after character 127.
pub fn long_name(last: char) -> String {
    let mut s = String::from("L");
    s.push_str(&"x".repeat(126));
    s.push(last);
    s
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum FnKind {
    /// An ordinary function of its parameters.
    Plain,
    /// `h(g, x[, y])`: calls its first parameter as a function.
    Higher,
    /// `r(n, x) = if(n - .5, ... r(n-1, ...) ..., base)`: depth bounded by `n`.
    Recursive,
    /// A user function named after a library function; it calls no user function.
    Hiding,
}

#[derive(Clone, Debug)]
struct FnSig {
    name: String,
    params: Vec<String>,
    kind: FnKind,
}

/// A global variable: its defining name and the spellings that refer to it.
#[derive(Clone, Debug)]
struct VarSig {
    name: String,
    refs: Vec<String>,
}

struct Gen {
    rng: Rng,
    noinput: bool,
    /// This case may use things that are fatal or fold into errors (undefined names, `/0`,
    /// `$0`, too few arguments, ...). Most cases do not, so that most runs get to evaluate.
    errors: bool,
    vars: Vec<VarSig>,
    funcs: Vec<FnSig>,
    /// Parameters of the function whose body is being generated.
    params: Vec<String>,
    /// Its function-valued parameter, if any.
    fn_param: Option<String>,
    /// User functions with an index below this may be called (bodies call only earlier
    /// functions, so calls always end).
    callable: usize,
    /// Generating a `Hiding` body: no user calls, no hideable library names.
    plain_lib_only: bool,
    /// Generating the argument of `in()`: only small numbers and no variables, since
    /// `in(1234567890)` walks over a billion fields (0.7 s in rcalc, much longer in a
    /// debug build of radcal).
    small: bool,
    /// Variables that the input format sets.
    input_names: Vec<String>,
}

/// Case `index` of the run with seed `seed`.
pub fn generate(seed: u64, index: usize) -> Case {
    let rng = Rng::new(case_seed(seed, index));
    let mut g = Gen {
        rng,
        noinput: false,
        errors: false,
        vars: Vec::new(),
        funcs: Vec::new(),
        params: Vec::new(),
        fn_param: None,
        callable: 0,
        plain_lib_only: false,
        small: false,
        input_names: Vec::new(),
    };
    g.case()
}

impl Gen {
    fn case(&mut self) -> Case {
        let r = &mut self.rng;
        let out = if r.percent(13) {
            Out::Text
        } else {
            Out::Binary
        };
        self.noinput = r.percent(13);
        self.errors = r.percent(25);
        let comma = out == Out::Text && !self.noinput && r.percent(20);
        let layout = match r.weighted(&[40, 25, 35]) {
            0 => Layout::Compact,
            1 => Layout::Spaced,
            _ => Layout::Noisy(r.next_u64()),
        };
        let input = if !self.noinput && r.percent(7) {
            let template = r.below(TEMPLATES.len());
            let kinds = format_fields(TEMPLATES[template].0);
            let n = r.range(1, 5);
            let lines = (0..n)
                .map(|_| {
                    if r.percent(20) {
                        FLine::Junk(
                            r.choose(&["junk", "", "1 2 3", "a=1", "x", ";;", "foo"])
                                .to_string(),
                        )
                    } else {
                        FLine::Rec(
                            kinds
                                .iter()
                                .map(|&num| {
                                    if num {
                                        r.choose(&[
                                            "0", "-0", "1", "-1", "2.5", "1e300", "0.5", "-3.25",
                                            "7", "1e-3", "12", "nan", "+4", ".5", "1e", "3",
                                        ])
                                    } else {
                                        r.choose(&["foo", "bar"])
                                    }
                                    .to_string()
                                })
                                .collect(),
                        )
                    }
                })
                .collect();
            self.input_names = TEMPLATES[template]
                .1
                .iter()
                .map(|s| s.to_string())
                .collect();
            Input::Format { template, lines }
        } else if !self.noinput && r.percent(6) {
            let n = r.range(1, 4);
            Input::Binary(
                (0..n)
                    .map(|_| [r.choose(DOUBLES), r.choose(DOUBLES), r.choose(DOUBLES)])
                    .collect(),
            )
        } else {
            let n = if r.percent(3) { 0 } else { r.range(1, 4) };
            let records = (0..n)
                .map(|_| {
                    let cols = if r.percent(85) { 3 } else { r.range(1, 5) };
                    (0..cols)
                        .map(|_| r.pick_weighted(FIELDS).to_string())
                        .collect()
                })
                .collect();
            Input::Text {
                records,
                sep: if comma {
                    ','
                } else if r.percent(20) {
                    ' '
                } else {
                    '\t'
                },
            }
        };
        let stmts = self.program();
        let mut opts = self.split(stmts);
        let mut out = out;
        if !comma && self.rng.percent(6) {
            out = Out::Text;
            let fields = self.format();
            let at = if self.rng.percent(75) { opts.len() } else { 0 };
            opts.insert(at, Opt::O(fields));
        }
        Case {
            opts,
            out,
            comma,
            input,
            layout,
        }
    }

    /// Splits the statements over one to three `-e` options, with `-n` first or between.
    fn split(&mut self, stmts: Vec<Stmt>) -> Vec<Opt> {
        let parts = if stmts.len() > 1 && self.rng.percent(35) {
            self.rng.range(2, 3.min(stmts.len()))
        } else {
            1
        };
        let mut cuts: Vec<usize> = (0..parts - 1)
            .map(|_| self.rng.range(1, stmts.len() - 1))
            .collect();
        cuts.sort_unstable();
        cuts.dedup();
        let mut opts = Vec::new();
        let mut start = 0;
        for c in cuts.into_iter().chain([stmts.len()]) {
            opts.push(Opt::E(stmts[start..c].to_vec()));
            start = c;
        }
        if self.noinput {
            // Usually first; sometimes after the first -e, which is then folded.
            let at = if opts.len() > 1 && self.rng.percent(40) {
                1
            } else {
                0
            };
            opts.insert(at, Opt::N);
        }
        opts
    }

    fn program(&mut self) -> Vec<Stmt> {
        // Names first, so that bodies may refer forward.
        let nvars = self.rng.range(1, 4);
        for i in 0..nvars {
            let special = self.rng.percent(8);
            let var = if special {
                match self.rng.below(6) {
                    0 => VarSig {
                        name: "sin".into(),
                        refs: vec!["sin".into()],
                    },
                    1 => VarSig {
                        name: "a.b".into(),
                        refs: vec!["a.b".into()],
                    },
                    2 => VarSig {
                        name: "x1.5".into(),
                        refs: vec!["x1.5".into()],
                    },
                    3 => VarSig {
                        name: "u`P".into(),
                        refs: vec!["u`P".into()],
                    },
                    4 => VarSig {
                        name: "PI".into(),
                        refs: vec!["PI".into()],
                    },
                    _ => VarSig {
                        name: long_name('a'),
                        refs: vec![long_name('a'), long_name('b')],
                    },
                }
            } else {
                let n = format!("v{i}");
                VarSig {
                    refs: vec![n.clone(), format!("`{n}"), format!("{n}`")],
                    name: n,
                }
            };
            if !self.vars.iter().any(|v| v.name == var.name) {
                self.vars.push(var);
            }
        }
        let nfuncs = self.rng.weighted(&[20, 35, 30, 15]);
        for i in 0..nfuncs {
            let kind = match self.rng.weighted(&[60, 15, 15, 6]) {
                0 => FnKind::Plain,
                1 => FnKind::Higher,
                2 => FnKind::Recursive,
                _ => FnKind::Hiding,
            };
            let (name, params) = match kind {
                FnKind::Plain | FnKind::Hiding => {
                    let n = self.rng.range(1, 3);
                    let pool: &[&str] = if self.rng.percent(15) {
                        &["a", "v0", "sin", "b", "x"]
                    } else {
                        &["a", "b", "c", "x", "y"]
                    };
                    let mut ps: Vec<String> = Vec::new();
                    while ps.len() < n {
                        let p = self.rng.pick(pool).to_string();
                        if !ps.contains(&p) {
                            ps.push(p);
                        }
                    }
                    let name = if kind == FnKind::Hiding {
                        let h = self.rng.pick(HIDEABLE).to_string();
                        if self.funcs.iter().any(|f| f.name == h) {
                            format!("f{i}")
                        } else {
                            h
                        }
                    } else {
                        format!("f{i}")
                    };
                    (name, ps)
                }
                FnKind::Higher => {
                    let mut ps = vec!["g".to_string(), "x".to_string()];
                    if self.rng.percent(30) {
                        ps.push("y".into());
                    }
                    (format!("h{i}"), ps)
                }
                FnKind::Recursive => (format!("r{i}"), vec!["n".into(), "x".into()]),
            };
            self.funcs.push(FnSig { name, params, kind });
        }

        let mut stmts = Vec::new();
        for i in 0..self.vars.len() {
            let v = self.vars[i].clone();
            let op = if self.rng.percent(20) { ':' } else { '=' };
            let depth = self.rng.range(1, 4) as u32;
            let mut body = self.expr(depth);
            if self.rng.percent(12) {
                // Self-reference: a running value across records.
                body = Expr::bin('+', Expr::name(&v.name), body);
            }
            let name = self.def_name(&v.name);
            stmts.push(Stmt::Def {
                name,
                params: vec![],
                op,
                body,
            });
        }
        for i in 0..self.funcs.len() {
            let f = self.funcs[i].clone();
            self.callable = i;
            self.params = f.params.clone();
            self.fn_param = None;
            self.plain_lib_only = false;
            let body = match f.kind {
                FnKind::Plain => {
                    let d = self.rng.range(1, 3) as u32;
                    self.expr(d)
                }
                FnKind::Hiding => {
                    self.plain_lib_only = true;
                    let d = self.rng.range(1, 3) as u32;
                    self.expr(d)
                }
                FnKind::Higher => {
                    self.fn_param = Some("g".into());
                    self.higher_body()
                }
                FnKind::Recursive => self.recursive_body(&f.name),
            };
            self.params.clear();
            self.fn_param = None;
            self.plain_lib_only = false;
            let op = if self.rng.percent(20) { ':' } else { '=' };
            let name = self.def_name(&f.name);
            stmts.push(Stmt::Def {
                name,
                params: f.params.clone(),
                op,
                body,
            });
        }
        self.callable = self.funcs.len();

        let nchan = self.rng.weighted(&[0, 45, 30, 15, 10]);
        for _ in 0..nchan {
            let n = self
                .rng
                .pick_weighted(&[
                    (30, "1"),
                    (25, "2"),
                    (18, "3"),
                    (10, "4"),
                    (4, "0"),
                    (2, "01"),
                    (2, " 2"),
                    (1, "6"),
                ])
                .to_string();
            let d = self.rng.range(2, 4) as u32;
            let body = self.expr(d);
            stmts.push(Stmt::Chan { n, body });
        }
        if self.rng.percent(12) {
            let op = if self.errors && self.rng.percent(25) {
                ':'
            } else {
                '='
            };
            let body = self.expr(2);
            stmts.push(Stmt::Def {
                name: "cond".into(),
                params: vec![],
                op,
                body,
            });
        }
        // Redefinitions: the last one wins; `:` and `=` stack; a variable that becomes a
        // function is no longer a variable.
        if self.rng.percent(6) && !stmts.is_empty() {
            let k = self.rng.below(stmts.len());
            if let Stmt::Def { name, params, .. } = stmts[k].clone() {
                // A function's new body calls no user function (so calls still end).
                let is_fn = !params.is_empty();
                let saved = std::mem::replace(&mut self.params, params.clone());
                let saved_callable = self.callable;
                if is_fn {
                    self.callable = 0;
                    self.plain_lib_only = true;
                }
                let body = self.expr(2);
                self.params = saved;
                self.callable = saved_callable;
                self.plain_lib_only = false;
                let op = if self.rng.percent(50) { ':' } else { '=' };
                stmts.push(Stmt::Def {
                    name,
                    params,
                    op,
                    body,
                });
            }
        }
        if self.errors && self.rng.percent(8) && !self.vars.is_empty() {
            let v = self.rng.pick(&self.vars).name.clone();
            stmts.push(Stmt::Def {
                name: v,
                params: vec!["a".into()],
                op: '=',
                body: Expr::bin('*', Expr::name("a"), Expr::num("2")),
            });
        }
        self.shuffle(&mut stmts);
        if self.errors && self.rng.percent(16) {
            stmts.push(Stmt::Raw(self.rng.pick(RAW).to_string()));
            self.shuffle(&mut stmts);
        }
        if self.errors && self.rng.percent(20) && !stmts.is_empty() {
            let k = self.rng.below(stmts.len());
            stmts[k] = Stmt::Raw(self.mutate(&stmts[k]));
        }
        stmts
    }

    /// An output format: one to three `${expr}` fields between literals.
    fn format(&mut self) -> Vec<OField> {
        let mut v = Vec::new();
        let n = self.rng.range(1, 3);
        for i in 0..n {
            let lit = self.rng.pick_weighted(&[
                (30, ""),
                (20, " "),
                (10, "  "),
                (10, "x="),
                (8, "\t"),
                (5, ","),
                (5, "$"),
                (5, " y= "),
            ]);
            if !lit.is_empty() || (i == 0 && self.rng.percent(30)) {
                v.push(OField::Lit(lit.to_string()));
            }
            let d = self.rng.range(0, 2) as u32;
            let expr = self.expr(d);
            let left = self.rng.choose(&[0, 0, 0, 1, 2, 4, 8]);
            let right = self.rng.choose(&[0, 0, 0, 1, 3, 6]);
            v.push(OField::Num { expr, left, right });
        }
        if self.rng.percent(30) {
            v.push(OField::Lit(self.rng.pick(&[" end", "\n", " "]).to_string()));
        }
        v
    }

    fn shuffle<T>(&mut self, xs: &mut [T]) {
        for i in (1..xs.len()).rev() {
            let j = self.rng.below(i + 1);
            xs.swap(i, j);
        }
    }

    /// A definition's name, sometimes with a context mark (all mean the global name here).
    fn def_name(&mut self, name: &str) -> String {
        if name.contains('`') || name.len() > 100 || !self.rng.percent(6) {
            return name.to_string();
        }
        if self.rng.percent(50) {
            format!("`{name}")
        } else {
            format!("{name}`")
        }
    }

    /// One edit of a statement's compact text: usually a syntax error, sometimes not.
    fn mutate(&mut self, st: &Stmt) -> String {
        let mut s: String = st.tokens().concat();
        let chars: Vec<char> = s.chars().collect();
        let at = self.rng.below(chars.len() + 1);
        let byte = |i: usize| chars[..i].iter().map(|c| c.len_utf8()).sum::<usize>();
        match self.rng.below(3) {
            0 if !chars.is_empty() => {
                let i = at.min(chars.len() - 1);
                s.replace_range(byte(i)..byte(i + 1), "");
            }
            1 if !chars.is_empty() => {
                let i = at.min(chars.len() - 1);
                let c = chars[i].to_string();
                s.insert_str(byte(i), &c);
            }
            _ => {
                let ins = self.rng.pick(&[
                    "-", "+", "(", ")", ",", ".", "e", "{", "}", "$", "*", "^", "1", "x", " 2",
                    "#", ":", "=", "`",
                ]);
                s.insert_str(byte(at), ins);
            }
        }
        s
    }

    fn higher_body(&mut self) -> Expr {
        let arg = self.expr(1);
        let call = if self.rng.percent(10) {
            let a2 = self.expr(1);
            Expr::call("g", vec![arg, a2])
        } else {
            Expr::call("g", vec![arg])
        };
        match self.rng.weighted(&[45, 25, 15, 15]) {
            0 => {
                let op = self.op();
                let other = self.expr(1);
                Expr::bin(op, call, other)
            }
            1 => call,
            2 => Expr::call("g", vec![call]),
            _ => {
                let f = self.rng.choose(&["floor", "sin", "exp"]);
                Expr::call(f, vec![call])
            }
        }
    }

    fn recursive_body(&mut self, me: &str) -> Expr {
        let cond = if self.rng.percent(70) {
            Expr::bin('-', Expr::name("n"), Expr::num(".5"))
        } else {
            Expr::name("n")
        };
        let step_arg = self.expr(1);
        let rec = Expr::call(
            me,
            vec![Expr::bin('-', Expr::name("n"), Expr::num("1")), step_arg],
        );
        let step = match self.rng.weighted(&[40, 25, 20, 15]) {
            0 => {
                let op = self.op();
                let other = self.expr(1);
                Expr::bin(op, rec, other)
            }
            1 => {
                let op = self.op();
                let other = self.expr(1);
                Expr::bin(op, other, rec)
            }
            2 => {
                let f = self.rng.choose(LIB1);
                Expr::call(f, vec![rec])
            }
            _ => {
                let a2 = self.expr(1);
                let rec2 = Expr::call(
                    me,
                    vec![Expr::bin('-', Expr::name("n"), Expr::num("1")), a2],
                );
                Expr::bin('+', rec, rec2)
            }
        };
        let base = self.expr(1);
        Expr::call("if", vec![cond, step, base])
    }

    fn op(&mut self) -> char {
        self.rng
            .pick_weighted(&[(25, '+'), (25, '-'), (25, '*'), (15, '/'), (10, '^')])
    }

    fn number(&mut self) -> Expr {
        if self.small {
            return Expr::num(
                self.rng
                    .choose(&["0", "1", "2", "3", "0.5", "2.5", "1e-3", "10"]),
            );
        }
        Expr::num(self.rng.pick_weighted(NUMS))
    }

    /// A number for one side of a binary operator: the rewrites care about 0 and 1.
    fn special_number(&mut self) -> Expr {
        let n = Expr::num(self.rng.pick_weighted(&[
            (30, "0"),
            (30, "1"),
            (15, "2"),
            (8, "0.5"),
            (5, "3"),
            (5, "0.1"),
            (4, "10"),
            (3, "0.0"),
        ]));
        if self.rng.percent(15) {
            Expr::Neg(Box::new(n))
        } else {
            n
        }
    }

    fn leaf(&mut self) -> Expr {
        let e = u32::from(self.errors);
        let w_col = if self.noinput || !self.input_names.is_empty() {
            e
        } else {
            25
        };
        let w_inp = if self.input_names.is_empty() || self.small {
            0
        } else {
            25
        };
        let w_par = if self.params.is_empty() || self.small {
            0
        } else {
            30
        };
        let w_var = if self.vars.is_empty() || self.small {
            0
        } else {
            18
        };
        let w_rec = if self.noinput { e * 3 } else { 3 };
        match self
            .rng
            .weighted(&[28, w_col, w_par, w_var, 3, w_rec, 3 * e, 2 * e, w_inp])
        {
            0 => self.number(),
            1 => Expr::Col(
                self.rng
                    .pick_weighted(&[
                        (30, "1"),
                        (30, "2"),
                        (25, "3"),
                        (3, "4"),
                        (2, "01"),
                        (2, " 2"),
                        (e, "0"),
                        (e, ""),
                        (1, "40"),
                    ])
                    .to_string(),
            ),
            2 => {
                let mut p = self.rng.pick(&self.params).clone();
                // Using a function-valued parameter as a value is fatal; keep it rare.
                if self.fn_param.as_ref() == Some(&p) && !(self.errors && self.rng.percent(10)) {
                    p = "x".into();
                }
                // `p`` names the global p, not the parameter.
                if self.rng.percent(3) {
                    Expr::Name(format!("{p}`"))
                } else {
                    Expr::Name(p)
                }
            }
            3 => {
                let v = self.rng.pick(&self.vars).clone();
                let r = if self.rng.percent(85) {
                    v.refs[0].clone()
                } else {
                    self.rng.pick(&v.refs).clone()
                };
                Expr::Name(r)
            }
            4 => Expr::name("PI"),
            5 => Expr::name(if self.rng.percent(60) {
                "recno"
            } else {
                "outno"
            }),
            6 => Expr::name(self.rng.choose(&["zz", "sin", "f0", "Pi", "cond"])),
            7 => Expr::name("v9"),
            _ => Expr::Name(self.rng.pick(&self.input_names).clone()),
        }
    }

    fn expr(&mut self, depth: u32) -> Expr {
        if depth == 0 || self.rng.percent(22) {
            return self.leaf();
        }
        let w_user = if self.plain_lib_only || self.callable == 0 || self.small {
            0
        } else {
            14
        };
        let w_in = if self.noinput { 0 } else { 3 };
        let w_g = if self.fn_param.is_some() { 6 } else { 0 };
        match self.rng.weighted(&[42, 10, 2, 7, 22, w_user, w_in, w_g]) {
            0 => {
                let op = self.op();
                let mut l = self.expr(depth - 1);
                let mut r = self.expr(depth - 1);
                if self.rng.percent(35) {
                    if self.rng.percent(50) {
                        l = self.special_number();
                    } else {
                        r = self.special_number();
                        if op == '/' && !self.errors && r.to_string_compact().contains('0') {
                            // `E/0` is fatal at parse time (with folding).
                            r = Expr::num("2");
                        }
                    }
                }
                Expr::bin(op, l, r)
            }
            1 => Expr::Neg(Box::new(self.expr(depth - 1))),
            2 => Expr::Pos(Box::new(self.expr(depth - 1))),
            3 => Expr::Paren(Box::new(self.expr(depth - 1))),
            4 => self.lib_call(depth),
            5 => self.user_call(depth),
            6 => {
                let a = if self.rng.percent(if self.errors { 50 } else { 85 }) {
                    Expr::num(
                        self.rng
                            .choose(&["0", "1", "2", "3", "-0.4", "2.6", "5", "1.4"]),
                    )
                } else {
                    let saved = self.small;
                    self.small = true;
                    let a = self.expr(depth - 1);
                    self.small = saved;
                    a
                };
                Expr::call("in", vec![a])
            }
            _ => {
                let a = self.expr(depth - 1);
                Expr::call("g", vec![a])
            }
        }
    }

    /// Perturbs the argument count now and then: too few (fatal only if the missing
    /// parameter is used) or too many (ignored).
    fn perturb_args(&mut self, depth: u32, args: &mut Vec<Expr>) {
        if self.rng.percent(6) {
            if args.len() > 1 && self.errors && self.rng.percent(50) {
                args.pop();
            } else {
                let extra = self.expr(depth.saturating_sub(1));
                args.push(extra);
            }
        }
    }

    fn lib_call(&mut self, depth: u32) -> Expr {
        let d = depth - 1;
        let name: &str = self.rng.pick_weighted(&[
            (16, "if"),
            (8, "select"),
            (7, "min"),
            (7, "max"),
            (4, "rand"),
            (4, "floor"),
            (3, "ceil"),
            (4, "sqrt"),
            (3, "exp"),
            (3, "log"),
            (2, "log10"),
            (4, "sin"),
            (3, "cos"),
            (2, "tan"),
            (2, "asin"),
            (2, "acos"),
            (2, "atan"),
            (3, "atan2"),
        ]);
        let name = if self.plain_lib_only && HIDEABLE.contains(&name) {
            "floor"
        } else {
            name
        };
        let mut args = match name {
            "if" => {
                let c = if self.rng.percent(25) {
                    Expr::num(self.rng.choose(&["0", "1", "-1", "0.0"]))
                } else {
                    self.expr(d)
                };
                vec![c, self.expr(d), self.expr(d)]
            }
            "select" => {
                let n = if self.rng.percent(50) {
                    let s = if self.errors {
                        self.rng
                            .choose(&["0", "1", "2", "3", "1.5", ".4", "2.5", "-.5", "-1"])
                    } else {
                        self.rng.choose(&["0", "1", "1.5", ".4", "-.5", "0.6"])
                    };
                    if let Some(p) = s.strip_prefix('-') {
                        Expr::Neg(Box::new(Expr::num(p)))
                    } else {
                        Expr::num(s)
                    }
                } else {
                    self.expr(d)
                };
                let k = self.rng.range(1, 4);
                let mut v = vec![n];
                for _ in 0..k {
                    v.push(self.expr(d));
                }
                v
            }
            "min" | "max" => {
                let k = self.rng.range(1, 3);
                (0..k).map(|_| self.expr(d)).collect()
            }
            "atan2" => vec![self.expr(d), self.expr(d)],
            _ => vec![self.expr(d)],
        };
        self.perturb_args(depth, &mut args);
        Expr::call(name, args)
    }

    /// A function name to pass as an argument.
    fn fn_arg(&mut self) -> Expr {
        let plain: Vec<String> = self.funcs[..self.callable]
            .iter()
            .filter(|f| matches!(f.kind, FnKind::Plain | FnKind::Hiding))
            .map(|f| f.name.clone())
            .collect();
        let w_user = if plain.is_empty() { 0 } else { 30 };
        let w_g = if self.fn_param.is_some() { 15 } else { 0 };
        let e = 2 * u32::from(self.errors);
        match self.rng.weighted(&[50, w_user, w_g, e, e]) {
            0 => Expr::name(self.rng.choose(LIB1)),
            1 => Expr::Name(self.rng.pick(&plain).clone()),
            2 => Expr::name("g"),
            3 => Expr::num("2"),
            _ => Expr::Name(
                self.vars
                    .first()
                    .map_or_else(|| "v0".to_string(), |v| v.name.clone()),
            ),
        }
    }

    fn user_call(&mut self, depth: u32) -> Expr {
        let d = depth - 1;
        let f = self.funcs[self.rng.below(self.callable)].clone();
        let mut args = match f.kind {
            FnKind::Plain | FnKind::Hiding => f.params.iter().map(|_| self.expr(d)).collect(),
            FnKind::Higher => {
                let mut v = vec![self.fn_arg()];
                for _ in 1..f.params.len() {
                    v.push(self.expr(d));
                }
                v
            }
            FnKind::Recursive => {
                let n = if self.rng.percent(65) {
                    let s = self.rng.choose(&["0", "1", "2", "3", "4", "2.5", "-1"]);
                    if let Some(p) = s.strip_prefix('-') {
                        Expr::Neg(Box::new(Expr::num(p)))
                    } else {
                        Expr::num(s)
                    }
                } else {
                    // floor(min(max(E, 0), 4)): finite depth whatever E is (NaN stops at once).
                    let e = self.expr(d);
                    Expr::call(
                        "floor",
                        vec![Expr::call(
                            "min",
                            vec![Expr::call("max", vec![e, Expr::num("0")]), Expr::num("4")],
                        )],
                    )
                };
                vec![n, self.expr(d)]
            }
        };
        self.perturb_args(depth, &mut args);
        Expr::Call(f.name, args)
    }
}

/// Hand-picked odd statements: syntax errors and lexical corners.
const RAW: &[&str] = &[
    "$1=--2",
    "q=1 2",
    "$9=2x",
    "$1=(1,2)",
    "q=.",
    "q=1e",
    "q=1e+",
    "q=0x10",
    "q=3---2",
    "q=#1",
    "q=1<2",
    "$5=1{a{b}c}+2",
    "q={unclosed",
    "q=1}",
    "_x=1",
    "f(`a)=1",
    "f()=1",
    "q=f(,1)",
    "$1=$",
    "q=\"s\"",
    "q=1==1",
    "q=2**2",
    "$=5",
    "a..b=3",
    "a.=1",
    "$7=a..b+a.",
    "$7 = 1.e2 + .5e1 + 007 + 1E+3",
    "$7=3e400",
    "$7=1e-400",
    "$7=-(-$1)",
    "$7=2^-2^-1",
    "$7=3*-2^2",
    "$7=-sin(PI/2)^2",
    "q(a,a)=a;$7=q(1,2)",
    "$7=if(1,2)",
    "$7=if(0,2)",
    "$7=atan2(1)",
    "$7=select(2.5,7,8)",
    "$7=f0",
    "$7=sin",
    "$7=v0(1)",
    "$7=zz(1)",
    "$7=in(-2)",
    "$7=$1/0",
    "$7=1/0",
    "$7=0/$2",
    "$7=0^$1",
    "$7=$1^0",
    "$7=1^$1",
    "$7=$1^1",
    "cond:1",
    "1x=2",
];

// ------------------------------------------------------------------------------------------
// Shrinking

/// Every case one simplification away from `c`, roughly biggest cuts first.
pub fn shrink(c: &Case) -> Vec<Case> {
    let mut out = Vec::new();
    // Whole options and statements.
    for i in 0..c.opts.len() {
        let mut d = c.clone();
        d.opts.remove(i);
        if d.opts.iter().any(|o| matches!(o, Opt::E(_))) {
            out.push(d);
        }
    }
    for i in 0..c.opts.len() {
        if let Opt::E(st) = &c.opts[i] {
            for j in 0..st.len() {
                let mut d = c.clone();
                if let Opt::E(st) = &mut d.opts[i] {
                    st.remove(j);
                }
                out.push(d);
            }
        }
    }
    // Two -e options into one.
    for i in 0..c.opts.len().saturating_sub(1) {
        if let (Opt::E(a), Opt::E(b)) = (&c.opts[i], &c.opts[i + 1]) {
            let mut d = c.clone();
            let mut joined = a.clone();
            joined.extend(b.iter().cloned());
            d.opts[i] = Opt::E(joined);
            d.opts.remove(i + 1);
            out.push(d);
        }
    }
    // Input records and fields.
    if !c.noinput() {
        match &c.input {
            Input::Text { records, sep } => {
                for i in 0..records.len() {
                    let mut r = records.clone();
                    r.remove(i);
                    let mut d = c.clone();
                    d.input = Input::Text {
                        records: r,
                        sep: *sep,
                    };
                    out.push(d);
                }
                for i in 0..records.len() {
                    for j in 0..records[i].len() {
                        let mut r = records.clone();
                        if j + 1 == r[i].len() {
                            r[i].pop();
                            let mut d = c.clone();
                            d.input = Input::Text {
                                records: r.clone(),
                                sep: *sep,
                            };
                            out.push(d);
                            r = records.clone();
                        }
                        for simple in ["0", "1"] {
                            if r[i][j] != simple && !(simple == "1" && r[i][j] == "0") {
                                r[i][j] = simple.to_string();
                                let mut d = c.clone();
                                d.input = Input::Text {
                                    records: r.clone(),
                                    sep: *sep,
                                };
                                out.push(d);
                            }
                        }
                    }
                }
                if *sep != '\t' && !c.comma {
                    let mut d = c.clone();
                    d.input = Input::Text {
                        records: records.clone(),
                        sep: '\t',
                    };
                    out.push(d);
                }
            }
            Input::Format { template, lines } => {
                let with = |l: Vec<FLine>| {
                    let mut d = c.clone();
                    d.input = Input::Format {
                        template: *template,
                        lines: l,
                    };
                    d
                };
                for i in 0..lines.len() {
                    let mut l = lines.clone();
                    l.remove(i);
                    out.push(with(l));
                }
                for i in 0..lines.len() {
                    if let FLine::Rec(v) = &lines[i] {
                        for j in 0..v.len() {
                            for simple in ["0", "1"] {
                                if v[j] != simple && !(simple == "1" && v[j] == "0") {
                                    let mut l = lines.clone();
                                    if let FLine::Rec(v) = &mut l[i] {
                                        v[j] = simple.to_string();
                                    }
                                    out.push(with(l));
                                }
                            }
                        }
                    }
                }
            }
            Input::Binary(recs) => {
                for i in 0..recs.len() {
                    let mut r = recs.clone();
                    r.remove(i);
                    let mut d = c.clone();
                    d.input = Input::Binary(r);
                    out.push(d);
                }
                for i in 0..recs.len() {
                    for j in 0..3 {
                        if recs[i][j].to_bits() != 0 {
                            let mut r = recs.clone();
                            r[i][j] = 0.0;
                            let mut d = c.clone();
                            d.input = Input::Binary(r);
                            out.push(d);
                        }
                    }
                }
            }
        }
    }
    if c.layout != Layout::Compact {
        let mut d = c.clone();
        d.layout = Layout::Compact;
        out.push(d);
    }
    // Output format fields.
    for i in 0..c.opts.len() {
        let Opt::O(fields) = &c.opts[i] else { continue };
        for j in 0..fields.len() {
            let mut alts: Vec<OField> = Vec::new();
            match &fields[j] {
                OField::Lit(t) if !t.is_empty() => alts.push(OField::Lit(String::new())),
                OField::Lit(_) => {}
                OField::Num { expr, left, right } => {
                    if *left > 0 || *right > 0 {
                        alts.push(OField::Num {
                            expr: expr.clone(),
                            left: 0,
                            right: 0,
                        });
                    }
                    let mut paths = Vec::new();
                    expr.paths(&mut Vec::new(), &mut paths);
                    for p in paths {
                        for repl in expr.at(&p).simpler() {
                            let mut e = expr.clone();
                            *e.at_mut(&p) = repl;
                            alts.push(OField::Num {
                                expr: e,
                                left: *left,
                                right: *right,
                            });
                        }
                    }
                }
            }
            if fields.len() > 1 {
                let mut d = c.clone();
                if let Opt::O(f) = &mut d.opts[i] {
                    f.remove(j);
                }
                out.push(d);
            }
            for a in alts {
                let mut d = c.clone();
                if let Opt::O(f) = &mut d.opts[i] {
                    f[j] = a;
                }
                out.push(d);
            }
        }
    }
    // Expressions, node by node from the root.
    for i in 0..c.opts.len() {
        let Opt::E(st) = &c.opts[i] else { continue };
        for j in 0..st.len() {
            if let Stmt::Raw(s) = &st[j] {
                let chars: Vec<char> = s.chars().collect();
                for k in 0..chars.len() {
                    let mut t = chars.clone();
                    t.remove(k);
                    let mut d = c.clone();
                    if let Opt::E(st) = &mut d.opts[i] {
                        st[j] = Stmt::Raw(t.into_iter().collect());
                    }
                    out.push(d);
                }
                continue;
            }
            if let Stmt::Def { params, .. } = &st[j]
                && params.len() > 1
            {
                let mut d = c.clone();
                if let Opt::E(st) = &mut d.opts[i]
                    && let Stmt::Def { params, .. } = &mut st[j]
                {
                    params.pop();
                }
                out.push(d);
            }
            let body = st[j].body().expect("not raw");
            let mut paths = Vec::new();
            body.paths(&mut Vec::new(), &mut paths);
            for p in paths {
                for repl in body.at(&p).simpler() {
                    let mut d = c.clone();
                    if let Opt::E(st) = &mut d.opts[i] {
                        *st[j].body_mut().expect("not raw").at_mut(&p) = repl;
                    }
                    out.push(d);
                }
            }
        }
    }
    out
}
