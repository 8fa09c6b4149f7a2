//! The resolved IR: expression nodes in an arena, one slot per qualified name, definitions.
//!
//! This is the shape calcomp itself works on (calcomp.h's EPNODE and VARDEF): a reference to a
//! name points at the name's *slot*, not at a definition, so redefining a name later changes
//! every caller; a slot holds a stack of definitions (a `=` on top of a `:`) beside the library
//! entry of the same name. Interpreter and JIT see only this, never the syntax tree.

pub(crate) mod shape;

use crate::syntax::ast::DefKind;
use crate::syntax::span::Span;

/// An expression node: an index into [`Module::nodes`] (and [`Module::spans`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub u32);

/// A qualified name's slot (calcomp's VARDEF): an index into [`Module::slots`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VarId(pub u32);

/// A definition: an index into [`Module::defs`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct DefId(pub u32);

/// A run of node ids in [`Module::lists`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct List {
    /// Index of the first item.
    pub start: u32,
    /// Number of items.
    pub len: u32,
}

/// What a call calls: a name's slot, or the function passed as parameter `k` (1-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Callee {
    /// The function defined (or in the library) under a name.
    Var(VarId),
    /// The function passed as parameter `k` of the function whose body this is.
    Arg(u32),
}

/// An expression node. Sums start from `+0.0` and products from `1.0`, as in calcomp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Node {
    /// A number.
    Num(f64),
    /// `$N`: an input channel of the host.
    Chan(i32),
    /// A name used as a value.
    Var(VarId),
    /// Parameter `k` (1-based) of the function whose body this is.
    Arg(u32),
    /// A call; `args` are lazy and evaluated at most once each.
    Call {
        /// The function called.
        func: Callee,
        /// The argument expressions, in order.
        args: List,
    },
    /// `-a`.
    Neg(NodeId),
    /// `s = 0; s += k1; s += k2; ...`
    Sum(List),
    /// `p = 1; p *= k1; ...`
    Prod(List),
    /// `a - b`.
    Sub(NodeId, NodeId),
    /// The denominator is evaluated first; a zero denominator gives 0 and a warning.
    Div(NodeId, NodeId),
    /// `a ^ b`: the exponent is evaluated first; an illegal power gives 0 and a warning.
    Pow(NodeId, NodeId),
}

/// The left-hand side of a definition.
#[derive(Debug, Clone, PartialEq)]
pub enum Lhs {
    /// A variable, `x = e`.
    Var,
    /// A function, `f(a, b) = e`.
    Func {
        /// The parameter names, in order.
        params: Vec<String>,
    },
}

/// Where a definition came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Origin {
    /// Index of the source text in [`Module::sources`], if any.
    pub source: Option<u32>,
    /// Where in that text (the default span when there is none).
    pub span: Span,
}

/// A definition (calcomp's EPNODE under a VARDEF): its body and how it was written.
#[derive(Debug, Clone, PartialEq)]
pub struct Def {
    /// The qualified name the definition was stored under.
    pub name: String,
    /// `=` or `:`.
    pub kind: DefKind,
    /// A variable, or a function and its parameters.
    pub lhs: Lhs,
    /// The root of the body's tree.
    pub body: NodeId,
    /// The source text and span it was read from.
    pub origin: Origin,
}

impl Def {
    /// Whether this defines a function (`f(a) = ...`) rather than a variable.
    pub fn is_func(&self) -> bool {
        matches!(self.lhs, Lhs::Func { .. })
    }
}

/// One qualified name: its definitions (top last) and its library function, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct Slot {
    /// The qualified name (context included, as calcomp's `qualname` makes it).
    pub name: String,
    /// Index into the library table.
    pub lib: Option<usize>,
    /// The definitions stacked on the name, oldest first; the last one is in force.
    pub defs: Vec<DefId>,
    /// References plus definitions; a slot with none is gone, as a freed VARDEF is.
    pub links: u32,
}

/// A source text that definitions came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Source {
    /// The file name, or `""` for a text given on the command line (`-e`).
    pub name: String,
    /// The whole text.
    pub text: String,
}

/// An output channel assignment `$N = e`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// The channel number N.
    pub chan: i32,
    /// The root of the expression written to the channel.
    pub body: NodeId,
    /// The source text and span it was read from.
    pub origin: Origin,
}

/// The resolved program.
#[derive(Debug, Clone, Default)]
pub struct Module {
    /// Every expression node, indexed by [`NodeId`]; nodes are never removed.
    pub nodes: Vec<Node>,
    /// The source span of each node, beside [`Module::nodes`].
    pub spans: Vec<Span>,
    /// The items of every [`List`] (sums, products, call arguments), end to end.
    pub lists: Vec<NodeId>,
    /// Every qualified name's slot, indexed by [`VarId`] (a slot whose links fell to 0 is
    /// gone, but keeps its index).
    pub slots: Vec<Slot>,
    /// The slot of each qualified name.
    pub by_name: std::collections::HashMap<String, VarId>,
    /// Every definition ever made, indexed by [`DefId`] (popped ones included).
    pub defs: Vec<Def>,
    /// Output channels in increasing channel order.
    pub outputs: Vec<Output>,
    /// The texts loaded, in order; [`Origin::source`] indexes them.
    pub sources: Vec<Source>,
}

impl Module {
    /// The node `id`.
    pub fn node(&self, id: NodeId) -> Node {
        self.nodes[id.0 as usize]
    }

    /// The source span of node `id`.
    pub fn span(&self, id: NodeId) -> Span {
        self.spans[id.0 as usize]
    }

    /// Adds a node and returns its id.
    pub fn add(&mut self, node: Node, span: Span) -> NodeId {
        let id = NodeId(u32::try_from(self.nodes.len()).expect("fewer than 2^32 nodes"));
        self.nodes.push(node);
        self.spans.push(span);
        id
    }

    /// Stores a list of node ids and returns it.
    pub fn list(&mut self, items: &[NodeId]) -> List {
        let start = u32::try_from(self.lists.len()).expect("fewer than 2^32 list items");
        self.lists.extend_from_slice(items);
        List {
            start,
            len: u32::try_from(items.len()).expect("short list"),
        }
    }

    /// The items of a list.
    pub fn items(&self, l: List) -> &[NodeId] {
        &self.lists[l.start as usize..(l.start + l.len) as usize]
    }

    /// Item `i` (0-based) of a list, if there is one.
    pub fn item(&self, l: List, i: usize) -> Option<NodeId> {
        (i < l.len as usize).then(|| self.lists[l.start as usize + i])
    }

    /// The slot `v`.
    pub fn slot(&self, v: VarId) -> &Slot {
        &self.slots[v.0 as usize]
    }

    /// The definition `d`.
    pub fn def(&self, d: DefId) -> &Def {
        &self.defs[d.0 as usize]
    }

    /// The definition in force for a slot (the top of its stack).
    pub fn top(&self, v: VarId) -> Option<DefId> {
        self.slot(v).defs.last().copied()
    }

    /// The children of a node, in evaluation order (calls: the arguments).
    pub fn kids(&self, id: NodeId) -> Vec<NodeId> {
        match self.node(id) {
            Node::Num(_) | Node::Chan(_) | Node::Var(_) | Node::Arg(_) => Vec::new(),
            Node::Call { args: l, .. } | Node::Sum(l) | Node::Prod(l) => self.items(l).to_vec(),
            Node::Neg(a) => vec![a],
            Node::Sub(a, b) | Node::Div(a, b) | Node::Pow(a, b) => vec![a, b],
        }
    }

    /// The slot of a live qualified name, exactly as written.
    pub fn lookup_exact(&self, qname: &str) -> Option<VarId> {
        self.by_name
            .get(qname)
            .copied()
            .filter(|v| self.slot(*v).links > 0)
    }

    /// Calls `f` for every slot referenced inside the tree at `id`.
    pub fn for_each_ref(&self, id: NodeId, f: &mut impl FnMut(VarId)) {
        match self.node(id) {
            Node::Var(v)
            | Node::Call {
                func: Callee::Var(v),
                ..
            } => f(v),
            _ => {}
        }
        for k in self.kids(id) {
            self.for_each_ref(k, f);
        }
    }

    /// Prints a node as `.cal` source (fully parenthesised where the tree is not n-ary).
    pub fn show(&self, id: NodeId) -> String {
        let join = |me: &Module, l: List, sep: &str| {
            me.items(l)
                .iter()
                .map(|&k| me.show(k))
                .collect::<Vec<_>>()
                .join(sep)
        };
        match self.node(id) {
            Node::Num(x) if x < 0.0 || (x == 0.0 && x.is_sign_negative()) => {
                format!("({})", num(x))
            }
            Node::Num(x) => num(x),
            Node::Chan(n) => format!("${n}"),
            Node::Var(v) => self.slot(v).name.clone(),
            Node::Arg(k) => format!("arg#{k}"),
            Node::Call { func, args } => {
                let f = match func {
                    Callee::Var(v) => self.slot(v).name.clone(),
                    Callee::Arg(k) => format!("arg#{k}"),
                };
                format!("{f}({})", join(self, args, ", "))
            }
            Node::Neg(a) => format!("-({})", self.show(a)),
            Node::Sum(l) => format!("({})", join(self, l, " + ")),
            Node::Prod(l) => format!("({})", join(self, l, " * ")),
            Node::Sub(a, b) => format!("({} - {})", self.show(a), self.show(b)),
            Node::Div(a, b) => format!("({} / {})", self.show(a), self.show(b)),
            Node::Pow(a, b) => format!("({} ^ {})", self.show(a), self.show(b)),
        }
    }
}

fn num(x: f64) -> String {
    struct N(f64);
    impl std::fmt::Display for N {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            crate::syntax::ast::fmt_number(self.0, f)
        }
    }
    N(x).to_string()
}
