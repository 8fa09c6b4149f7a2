//! Structural identities of trees: equal shapes, equal values (numbers by their bits).

use super::{Callee, Module, Node, NodeId};
use std::collections::HashMap;
use std::fmt::Write as _;

/// A structural key of a tree: equal keys, equal values (numbers by their bits).
pub(crate) fn key(m: &Module, id: NodeId, out: &mut String) {
    match m.node(id) {
        Node::Num(x) => {
            let _ = write!(out, "n{:x}", x.to_bits());
        }
        Node::Chan(k) => {
            let _ = write!(out, "c{k}");
        }
        Node::Var(v) => {
            let _ = write!(out, "v{}", v.0);
        }
        Node::Arg(k) => {
            let _ = write!(out, "a{k}");
        }
        Node::Call { func, args } => {
            match func {
                Callee::Var(v) => {
                    let _ = write!(out, "f{}(", v.0);
                }
                Callee::Arg(k) => {
                    let _ = write!(out, "F{k}(");
                }
            }
            for &a in m.items(args) {
                key(m, a, out);
                out.push(',');
            }
            out.push(')');
        }
        Node::Neg(a) => {
            out.push_str("-(");
            key(m, a, out);
            out.push(')');
        }
        Node::Sum(l) | Node::Prod(l) => {
            out.push_str(if matches!(m.node(id), Node::Sum(_)) {
                "+("
            } else {
                "*("
            });
            for &a in m.items(l) {
                key(m, a, out);
                out.push(',');
            }
            out.push(')');
        }
        Node::Sub(a, b) | Node::Div(a, b) | Node::Pow(a, b) => {
            out.push_str(match m.node(id) {
                Node::Sub(..) => "s(",
                Node::Div(..) => "d(",
                _ => "p(",
            });
            key(m, a, out);
            out.push(',');
            key(m, b, out);
            out.push(')');
        }
    }
}

/// Structural identities of trees, as [`key`] gives them but as numbers: equal ids, equal
/// trees (numbers by their bits); each node's id is computed once, from its children's.
#[derive(Default)]
pub(crate) struct Shapes {
    of: HashMap<NodeId, u32>,
    ids: HashMap<(u8, u64, Vec<u32>), u32>,
}

impl Shapes {
    pub(crate) fn id(&mut self, m: &Module, id: NodeId) -> u32 {
        if let Some(&s) = self.of.get(&id) {
            return s;
        }
        let wide = |k: i32| u64::from(k.cast_unsigned());
        let (tag, x, kids): (u8, u64, Vec<NodeId>) = match m.node(id) {
            Node::Num(x) => (0, x.to_bits(), Vec::new()),
            Node::Chan(k) => (1, wide(k), Vec::new()),
            Node::Var(v) => (2, u64::from(v.0), Vec::new()),
            Node::Arg(k) => (3, u64::from(k), Vec::new()),
            Node::Call {
                func: Callee::Var(v),
                args,
            } => (4, u64::from(v.0), m.items(args).to_vec()),
            Node::Call {
                func: Callee::Arg(k),
                args,
            } => (5, u64::from(k), m.items(args).to_vec()),
            Node::Neg(a) => (6, 0, vec![a]),
            Node::Sum(l) => (7, 0, m.items(l).to_vec()),
            Node::Prod(l) => (8, 0, m.items(l).to_vec()),
            Node::Sub(a, b) => (9, 0, vec![a, b]),
            Node::Div(a, b) => (10, 0, vec![a, b]),
            Node::Pow(a, b) => (11, 0, vec![a, b]),
        };
        let kids: Vec<u32> = kids.into_iter().map(|k| self.id(m, k)).collect();
        let fresh = u32::try_from(self.ids.len()).unwrap_or(u32::MAX);
        let s = *self.ids.entry((tag, x, kids)).or_insert(fresh);
        self.of.insert(id, s);
        s
    }
}
