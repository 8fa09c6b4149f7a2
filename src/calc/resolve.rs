//! Syntax tree to IR: name resolution with contexts (caldefn.c), parameters to `Arg`, and the
//! parse-time rewrites of cal-language.md §3.3 (calexpr.c `getE1`..`getE5`, `rconst`).
//!
//! The rewrites run on each IR node as soon as its children are built, in the order
//! Radiance's recursive-descent parser applies them, because folding evaluates constants and
//! constant functions against whatever is defined at that moment.

use crate::calc::env::Env;
use crate::calc::{Calc, Errno, Fatal};
use crate::ir::{Callee, Def, Lhs, Node, NodeId, Origin, Slot, VarId};
use crate::syntax::ast::{self, BinOp, DefKind, ExprKind};
use crate::syntax::names::{CNTXMARK, truncate};
use crate::syntax::span::Span;

impl Calc {
    /// The qualified form of `name` at context level `lvl` (caldefn.c `qualname`), or `None`
    /// past the global level or for an explicit name at any level but 0.
    pub fn qualname(&self, name: &str, lvl: usize) -> Option<String> {
        let (local, nam) = match name.strip_prefix(CNTXMARK) {
            Some(rest) => (true, rest),
            None => (false, name),
        };
        if local && lvl > 0 {
            return None;
        }
        if let Some(global) = nam.strip_suffix(CNTXMARK) {
            return (lvl == 0).then(|| global.to_owned());
        }
        let mut ctx = self.context.as_str();
        for _ in 0..lvl {
            if ctx.is_empty() {
                return None;
            }
            let rest = &ctx[1..];
            ctx = &rest[rest.find(CNTXMARK).unwrap_or(rest.len())..];
        }
        Some(format!("{nam}{ctx}"))
    }

    /// The most qualified live slot for `name` (caldefn.c `varlookup`).
    pub fn lookup(&self, name: &str) -> Option<VarId> {
        (0..)
            .map_while(|lvl| self.qualname(name, lvl))
            .find_map(|q| self.module.lookup_exact(&q))
    }

    /// A new link to the slot `name` resolves to, creating it if need be (`varinsert`).
    pub(crate) fn insert(&mut self, name: &str) -> VarId {
        if let Some(v) = self.lookup(name) {
            self.module.slots[v.0 as usize].links += 1;
            return v;
        }
        let lib = self.lib_lookup(name);
        let qname = match lib {
            Some(_) => name.to_owned(),
            None => self.qualname(name, 0).unwrap_or_else(|| name.to_owned()),
        };
        self.revive(qname, lib)
    }

    /// Like [`Calc::insert`] for a name that is already qualified.
    pub(crate) fn insert_exact(&mut self, qname: &str) -> VarId {
        if let Some(v) = self.module.lookup_exact(qname) {
            self.module.slots[v.0 as usize].links += 1;
            return v;
        }
        let lib = self.lib_lookup(qname);
        self.revive(qname.to_owned(), lib)
    }

    fn revive(&mut self, qname: String, lib: Option<usize>) -> VarId {
        if let Some(&v) = self.module.by_name.get(&qname) {
            let s = &mut self.module.slots[v.0 as usize];
            s.lib = lib;
            s.links = 1;
            return v;
        }
        let v = VarId(u32::try_from(self.module.slots.len()).expect("fewer than 2^32 names"));
        self.module.slots.push(Slot {
            name: qname.clone(),
            lib,
            defs: Vec::new(),
            links: 1,
        });
        self.module.by_name.insert(qname, v);
        v
    }

    /// Drops one link to a slot (caldefn.c `varfree`).
    pub(crate) fn unlink(&mut self, v: VarId) {
        let s = &mut self.module.slots[v.0 as usize];
        s.links = s.links.saturating_sub(1);
    }

    /// Drops the links held by a tree that is being thrown away (calexpr.c `epfree`).
    pub(crate) fn release(&mut self, id: NodeId) {
        let mut refs = Vec::new();
        self.module.for_each_ref(id, &mut |v| refs.push(v));
        for v in refs {
            self.unlink(v);
        }
    }

    /// Lowers a definition (caldefn.c `egetdefn`).
    pub(crate) fn lower_def(
        &mut self,
        d: &ast::Def,
        source: Option<u32>,
        env: &mut dyn Env,
    ) -> Result<Def, Fatal> {
        let name = truncate(&d.name.name).to_owned();
        let params = match &d.params {
            None => None,
            Some(ps) => {
                let mut names = Vec::with_capacity(ps.len());
                for p in ps {
                    if !p.name.starts_with(|c: char| c.is_ascii_alphabetic())
                        || p.name.contains(CNTXMARK)
                    {
                        return Err(Fatal::syntax(
                            "illegal parameter name",
                            source,
                            p.span.start as usize,
                        ));
                    }
                    names.push(truncate(&p.name).to_owned());
                }
                Some(names)
            }
        };
        let body = self.lower_expr(&d.body, params.as_deref(), source, env)?;
        if self.optimized {
            self.optimize_node(body);
        }
        let qname = self.qualname(&name, 0).unwrap_or(name);
        let lhs = match params {
            None => Lhs::Var,
            Some(params) => Lhs::Func { params },
        };
        Ok(Def {
            name: qname,
            kind: d.kind,
            lhs,
            body,
            origin: Origin {
                source,
                span: d.span,
            },
        })
    }

    /// Lowers an expression, applying the parse-time rewrites of the host.
    pub(crate) fn lower_expr(
        &mut self,
        e: &ast::Expr,
        params: Option<&[String]>,
        source: Option<u32>,
        env: &mut dyn Env,
    ) -> Result<NodeId, Fatal> {
        let span = e.span;
        match &e.kind {
            ExprKind::Num(x) => Ok(self.module.add(Node::Num(*x), span)),
            ExprKind::Chan(n) => {
                if !self.features.inchan {
                    return Err(Fatal::syntax(
                        "unexpected character",
                        source,
                        span.start as usize,
                    ));
                }
                Ok(self.module.add(Node::Chan(*n), span))
            }
            ExprKind::Name(n) => {
                if !self.features.variables {
                    return Err(Fatal::syntax("'(' expected", source, span.end as usize));
                }
                let n = truncate(n);
                let node = match param_index(params, n) {
                    Some(k) => Node::Arg(k),
                    None => Node::Var(self.insert(n)),
                };
                let id = self.module.add(node, span);
                self.fold_const_ref(id, source, env)
            }
            ExprKind::Call { func, args } => {
                let name = truncate(&func.name);
                let callee = match param_index(params, name) {
                    Some(k) => Callee::Arg(k),
                    None => Callee::Var(self.insert(name)),
                };
                let mut kids = Vec::with_capacity(args.len());
                for a in args {
                    kids.push(self.lower_expr(a, params, source, env)?);
                }
                let args = self.module.list(&kids);
                let id = self.module.add(Node::Call { func: callee, args }, span);
                self.fold_const_ref(id, source, env)
            }
            ExprKind::Neg(inner) => {
                let x = self.lower_expr(inner, params, source, env)?;
                Ok(match self.module.node(x) {
                    Node::Num(v) => self.module.add(Node::Num(-v), span),
                    Node::Neg(y) => y,
                    _ => self.module.add(Node::Neg(x), span),
                })
            }
            ExprKind::Binary { op, lhs, rhs } => {
                let a = self.lower_expr(lhs, params, source, env)?;
                let b = self.lower_expr(rhs, params, source, env)?;
                self.binary(*op, a, b, span, source, env)
            }
        }
    }

    /// Builds `a op b` and applies calexpr.c's rewrites for that operator.
    fn binary(
        &mut self,
        op: BinOp,
        a: NodeId,
        b: NodeId,
        span: Span,
        source: Option<u32>,
        env: &mut dyn Env,
    ) -> Result<NodeId, Fatal> {
        let node = match op {
            BinOp::Add | BinOp::Mul => {
                let l = self.module.list(&[a, b]);
                if op == BinOp::Add {
                    Node::Sum(l)
                } else {
                    Node::Prod(l)
                }
            }
            BinOp::Sub => Node::Sub(a, b),
            BinOp::Div => Node::Div(a, b),
            BinOp::Pow => Node::Pow(a, b),
        };
        let id = self.module.add(node, span);
        if !self.features.rconst {
            return Ok(id);
        }
        let num = |me: &Calc, n: NodeId| match me.module.node(n) {
            Node::Num(x) => Some(x),
            _ => None,
        };
        let (na, nb) = (num(self, a), num(self, b));
        // The -ffast-math builds compare with `ucomisd` and look only at the zero flag, so a
        // NaN constant equals 0 and 1 in these rewrites (`$1^sqrt(-1)` is 1, verified).
        let ieee = self.mode == crate::calc::ErrorMode::Ieee;
        let zero = |x: f64| x == 0.0 || (ieee && x.is_nan());
        let one = |x: f64| x == 1.0 || (ieee && x.is_nan());
        match op {
            BinOp::Add | BinOp::Sub => match (na, nb) {
                (Some(_), Some(_)) => self.rconst(id, source, env),
                (None, Some(c)) if op == BinOp::Sub => {
                    let neg = self.module.add(Node::Num(-c), self.module.span(b));
                    let l = self.module.list(&[a, neg]);
                    Ok(self.module.add(Node::Sum(l), span))
                }
                _ => Ok(id),
            },
            BinOp::Mul | BinOp::Div => match (na, nb) {
                (Some(_), Some(_)) => self.rconst(id, source, env),
                (_, Some(c)) if op == BinOp::Div => {
                    if zero(c) {
                        return Err(Fatal::syntax(
                            "divide by zero constant",
                            source,
                            self.caret_after(source, span),
                        ));
                    }
                    let inv = self.module.add(Node::Num(1.0 / c), self.module.span(b));
                    let l = self.module.list(&[a, inv]);
                    Ok(self.module.add(Node::Prod(l), span))
                }
                (_, Some(c)) if zero(c) => {
                    self.release(a);
                    Ok(b)
                }
                (Some(z), None) if zero(z) => {
                    self.release(b);
                    Ok(a)
                }
                _ => Ok(id),
            },
            BinOp::Pow => match (na, nb) {
                (Some(_), Some(_)) => self.rconst(id, source, env),
                (Some(z), _) if zero(z) => {
                    self.release(b);
                    Ok(a)
                }
                _ if nb.is_some_and(zero) || na.is_some_and(one) => {
                    self.release(a);
                    self.release(b);
                    Ok(self.module.add(Node::Num(1.0), span))
                }
                _ if nb.is_some_and(one) => Ok(a),
                _ => Ok(id),
            },
        }
    }

    /// Folds a reference to a constant variable or a constant call with constant arguments.
    fn fold_const_ref(
        &mut self,
        id: NodeId,
        source: Option<u32>,
        env: &mut dyn Env,
    ) -> Result<NodeId, Fatal> {
        if self.features.rconst && self.is_const_var(id) {
            self.rconst(id, source, env)
        } else {
            Ok(id)
        }
    }

    /// Evaluates a constant tree now and replaces it by its value (calexpr.c `rconst`).
    fn rconst(
        &mut self,
        id: NodeId,
        source: Option<u32>,
        env: &mut dyn Env,
    ) -> Result<NodeId, Fatal> {
        self.errno = Errno::None;
        let v = self.eval_top(id, env)?;
        if self.errno != Errno::None {
            let span = self.module.span(id);
            return Err(Fatal::syntax(
                "bad constant expression",
                source,
                self.caret_after(source, span),
            ));
        }
        self.release(id);
        Ok(self.module.add(Node::Num(v), self.module.span(id)))
    }

    /// calexpr.c `isconstvar`.
    fn is_const_var(&self, id: NodeId) -> bool {
        match self.module.node(id) {
            Node::Call { func, args } if self.features.functions => {
                let Callee::Var(f) = func else { return false };
                self.is_const_fun(f)
                    && self
                        .module
                        .items(args)
                        .iter()
                        .all(|&a| match self.module.node(a) {
                            Node::Num(_) => true,
                            Node::Var(v) => self.is_const_fun(v),
                            _ => false,
                        })
            }
            Node::Var(v) => self.module.top(v).is_some_and(|d| {
                let d = self.module.def(d);
                d.kind == DefKind::Const && !(self.features.functions && d.is_func())
            }),
            _ => false,
        }
    }

    /// calexpr.c `isconstfun`.
    fn is_const_fun(&self, v: VarId) -> bool {
        match self.module.top(v) {
            Some(d) => {
                let d = self.module.def(d);
                d.is_func() && d.kind == DefKind::Const
            }
            None => self
                .module
                .slot(v)
                .lib
                .is_some_and(|l| self.library[l].constant),
        }
    }

    /// Where Radiance's scanner stands after `span`: the next character that is not blank.
    fn caret_after(&self, source: Option<u32>, span: Span) -> usize {
        let end = span.end as usize;
        match self.source(source) {
            Some(s) if end <= s.text.len() => {
                let rest = &s.text[end..];
                end + (rest.len() - rest.trim_start().len())
            }
            _ => end,
        }
    }
}

/// Index (1-based) of the first parameter called `name`.
fn param_index(params: Option<&[String]>, name: &str) -> Option<u32> {
    let i = params?.iter().position(|p| p == name)?;
    u32::try_from(i + 1).ok()
}
