//! The syntax tree of a `.cal` text, as written (no rewrites), with byte spans.
//!
//! `Display` prints a tree back as `.cal` source that parses to the same tree (spans aside).

use crate::syntax::span::Span;
use std::fmt;

/// A parsed text: its statements in order (empty statements are dropped).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Program {
    /// The statements, in the order of the text.
    pub stmts: Vec<Stmt>,
}

/// One statement: a definition or, in rcalc's output part, an output channel.
#[derive(Debug, Clone, PartialEq)]
pub enum Stmt {
    /// `name = e`, `name : e`, `f(a,b) = e`, `f(a,b) : e`.
    Def(Def),
    /// `$N = e` (an output channel, rcalc only).
    Chan(ChanDef),
}

impl Stmt {
    /// The span of the whole statement (without its `;`).
    pub fn span(&self) -> Span {
        match self {
            Stmt::Def(d) => d.span,
            Stmt::Chan(c) => c.span,
        }
    }
}

/// `=` (a variable, cached per evaluation tick) or `:` (a constant, evaluated once).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DefKind {
    /// `=`: evaluated again when its inputs may have changed (calcomp's `VAR`).
    Var,
    /// `:`: evaluated once and frozen (calcomp's `CONST`).
    Const,
}

impl DefKind {
    /// The operator as written, `=` or `:`.
    pub fn symbol(self) -> char {
        match self {
            DefKind::Var => '=',
            DefKind::Const => ':',
        }
    }
}

/// A name as written, with its place in the text.
#[derive(Debug, Clone, PartialEq)]
pub struct Ident {
    /// The name, exactly as written.
    pub name: String,
    /// Where the name is written.
    pub span: Span,
}

/// A definition of a variable (`x = e`, `x : e`) or a function (`f(a, b) = e`).
#[derive(Debug, Clone, PartialEq)]
pub struct Def {
    /// The name defined.
    pub name: Ident,
    /// `None` for a variable, the parameters for a function.
    pub params: Option<Vec<Ident>>,
    /// `=` or `:`.
    pub kind: DefKind,
    /// The expression on the right of the operator.
    pub body: Expr,
    /// The whole definition, name to end of body.
    pub span: Span,
}

/// An output channel's definition, `$N = e` (rcalc's output part).
#[derive(Debug, Clone, PartialEq)]
pub struct ChanDef {
    /// The channel number N.
    pub chan: i32,
    /// Where `$N` is written.
    pub chan_span: Span,
    /// The expression whose value is written to the channel.
    pub body: Expr,
    /// The whole definition, `$N` to end of body.
    pub span: Span,
}

/// A binary operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BinOp {
    /// `+`.
    Add,
    /// `-`.
    Sub,
    /// `*`.
    Mul,
    /// `/`.
    Div,
    /// `^` (right-associative).
    Pow,
}

impl BinOp {
    /// The operator as written.
    pub fn symbol(self) -> char {
        match self {
            BinOp::Add => '+',
            BinOp::Sub => '-',
            BinOp::Mul => '*',
            BinOp::Div => '/',
            BinOp::Pow => '^',
        }
    }
}

/// An expression node and its place in the text.
#[derive(Debug, Clone, PartialEq)]
pub struct Expr {
    /// What the node is.
    pub kind: ExprKind,
    /// The text the node was parsed from.
    pub span: Span,
}

/// The kinds of expression node.
#[derive(Debug, Clone, PartialEq)]
pub enum ExprKind {
    /// A number (the parser makes none negative: `-2` is `Neg` of `2`).
    Num(f64),
    /// `$N` (an input column in rcalc, a ray channel in rtrace).
    Chan(i32),
    /// A name used as a value.
    Name(String),
    /// `f(a, ...)`: at least one argument.
    Call {
        /// The function called, by name.
        func: Ident,
        /// The arguments, in order.
        args: Vec<Expr>,
    },
    /// Unary minus (applies to a primary only: `-x^2` is `(-x)^2`).
    Neg(Box<Expr>),
    /// `lhs op rhs`.
    Binary {
        /// The operator.
        op: BinOp,
        /// The left operand.
        lhs: Box<Expr>,
        /// The right operand.
        rhs: Box<Expr>,
    },
}

impl Expr {
    /// Calls `f` on this node and every node below it, parents first.
    pub fn walk<'a>(&'a self, f: &mut impl FnMut(&'a Expr)) {
        f(self);
        match &self.kind {
            ExprKind::Num(_) | ExprKind::Chan(_) | ExprKind::Name(_) => {}
            ExprKind::Call { args, .. } => args.iter().for_each(|a| a.walk(f)),
            ExprKind::Neg(e) => e.walk(f),
            ExprKind::Binary { lhs, rhs, .. } => {
                lhs.walk(f);
                rhs.walk(f);
            }
        }
    }

    /// Binding level for printing: 1 sums, 2 products, 3 powers, 4 unary, 5 primaries.
    fn level(&self) -> u8 {
        match &self.kind {
            ExprKind::Binary {
                op: BinOp::Add | BinOp::Sub,
                ..
            } => 1,
            ExprKind::Binary {
                op: BinOp::Mul | BinOp::Div,
                ..
            } => 2,
            ExprKind::Binary { op: BinOp::Pow, .. } => 3,
            ExprKind::Neg(_) => 4,
            _ => 5,
        }
    }
}

/// Writes a number so that the lexer reads back the same double.
pub fn fmt_number(x: f64, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    if x.is_infinite() {
        f.write_str(if x > 0.0 { "1e999" } else { "-1e999" })
    } else if x.is_nan() {
        f.write_str("(0/0)")
    } else {
        // Both forms are the shortest text that reads back as `x`; the plain one unless it
        // is long (1e-300 would take 300 zeros).
        let plain = x.to_string();
        if plain.len() <= 24 {
            f.write_str(&plain)
        } else {
            write!(f, "{x:e}")
        }
    }
}

fn paren(f: &mut fmt::Formatter<'_>, e: &Expr, wrap: bool) -> fmt::Result {
    if wrap {
        write!(f, "({e})")
    } else {
        write!(f, "{e}")
    }
}

impl fmt::Display for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.kind {
            ExprKind::Num(x) if *x < 0.0 || (*x == 0.0 && x.is_sign_negative()) => {
                f.write_str("(")?;
                fmt_number(*x, f)?;
                f.write_str(")")
            }
            ExprKind::Num(x) => fmt_number(*x, f),
            ExprKind::Chan(n) => write!(f, "${n}"),
            ExprKind::Name(n) => f.write_str(n),
            ExprKind::Call { func, args } => {
                write!(f, "{}(", func.name)?;
                for (i, a) in args.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "{a}")?;
                }
                f.write_str(")")
            }
            ExprKind::Neg(e) => {
                f.write_str("-")?;
                paren(f, e, e.level() < 5)
            }
            ExprKind::Binary { op, lhs, rhs } => {
                let me = self.level();
                // Left-associative levels need parens on the right at the same level;
                // `^` is right-associative, so the other way round.
                let (lw, rw) = if *op == BinOp::Pow {
                    (lhs.level() <= me, rhs.level() < me)
                } else {
                    (lhs.level() < me, rhs.level() <= me)
                };
                paren(f, lhs, lw)?;
                write!(f, " {} ", op.symbol())?;
                paren(f, rhs, rw)
            }
        }
    }
}

impl fmt::Display for Stmt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Stmt::Def(d) => {
                f.write_str(&d.name.name)?;
                if let Some(ps) = &d.params {
                    let names: Vec<&str> = ps.iter().map(|p| p.name.as_str()).collect();
                    write!(f, "({})", names.join(", "))?;
                }
                write!(f, " {} {}", d.kind.symbol(), d.body)
            }
            Stmt::Chan(c) => write!(f, "${} = {}", c.chan, c.body),
        }
    }
}

impl fmt::Display for Program {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for s in &self.stmts {
            writeln!(f, "{s};")?;
        }
        Ok(())
    }
}

/// A binary node spanning `l..r` (used by the grammar).
pub fn bin(op: BinOp, lhs: Expr, rhs: Expr, l: usize, r: usize) -> Expr {
    Expr {
        kind: ExprKind::Binary {
            op,
            lhs: Box::new(lhs),
            rhs: Box::new(rhs),
        },
        span: Span::new(l, r),
    }
}

impl Program {
    /// The same tree with every span set to `Span::default()`, to compare trees by shape.
    pub fn without_spans(&self) -> Program {
        let mut p = self.clone();
        for s in &mut p.stmts {
            match s {
                Stmt::Def(d) => {
                    d.span = Span::default();
                    d.name.span = Span::default();
                    d.params
                        .iter_mut()
                        .flatten()
                        .for_each(|p| p.span = Span::default());
                    d.body.clear_spans();
                }
                Stmt::Chan(c) => {
                    c.span = Span::default();
                    c.chan_span = Span::default();
                    c.body.clear_spans();
                }
            }
        }
        p
    }
}

impl Expr {
    /// The same tree with every span set to `Span::default()`.
    pub fn without_spans(&self) -> Expr {
        let mut e = self.clone();
        e.clear_spans();
        e
    }

    fn clear_spans(&mut self) {
        self.span = Span::default();
        match &mut self.kind {
            ExprKind::Num(_) | ExprKind::Chan(_) | ExprKind::Name(_) => {}
            ExprKind::Call { func, args } => {
                func.span = Span::default();
                args.iter_mut().for_each(Expr::clear_spans);
            }
            ExprKind::Neg(e) => e.clear_spans(),
            ExprKind::Binary { lhs, rhs, .. } => {
                lhs.clear_spans();
                rhs.clear_spans();
            }
        }
    }
}
