//! The optimiser pass (caldefn.c `doptimize`, calexpr.c `epoptimize`/`epflatten`): nested sums
//! and products become n-ary nodes, and with folding on, their numbers are merged into one, in
//! order of appearance, at the place of the first (so `$1*0.1*3` is `$1*0.30000000000000004`).

use crate::calc::Calc;
use crate::ir::{List, Node, NodeId};

impl Calc {
    /// Optimises every definition and output now, and every statement loaded from now on.
    pub fn optimize(&mut self) {
        if self.optimized {
            return;
        }
        self.optimized = true;
        let bodies: Vec<NodeId> = self
            .module
            .slots
            .iter()
            .filter(|s| s.links > 0)
            .filter_map(|s| s.defs.last())
            .map(|&d| self.module.def(d).body)
            .chain(self.module.outputs.iter().map(|o| o.body))
            .collect();
        for b in bodies {
            self.optimize_node(b);
        }
        // Bodies that became numbers keep them in their memo slots (see `push_def`).
        for (d, def) in self.module.defs.iter().enumerate() {
            if let Node::Num(x) = self.module.node(def.body) {
                self.memo[d].value = x;
            }
        }
    }

    /// Flattens and merges the tree at `id`, in place.
    pub(crate) fn optimize_node(&mut self, id: NodeId) {
        if let Node::Sum(l) | Node::Prod(l) = self.module.node(id) {
            let sum = matches!(self.module.node(id), Node::Sum(_));
            self.flatten(id, l, sum);
        }
        for k in self.module.kids(id) {
            self.optimize_node(k);
        }
    }

    fn flatten(&mut self, id: NodeId, l: List, sum: bool) {
        let mut kids = Vec::with_capacity(l.len as usize);
        let mut stack: Vec<NodeId> = self.module.items(l).iter().rev().copied().collect();
        while let Some(k) = stack.pop() {
            match self.module.node(k) {
                Node::Sum(inner) if sum => stack.extend(self.module.items(inner).iter().rev()),
                Node::Prod(inner) if !sum => stack.extend(self.module.items(inner).iter().rev()),
                _ => kids.push(k),
            }
        }
        if self.features.rconst {
            let mut first: Option<usize> = None;
            let mut combined = 0.0;
            let mut keep = Vec::with_capacity(kids.len());
            for &k in &kids {
                match (self.module.node(k), first) {
                    (Node::Num(x), None) => {
                        first = Some(keep.len());
                        combined = x;
                        keep.push(k);
                    }
                    (Node::Num(x), Some(_)) => {
                        if sum {
                            combined += x;
                        } else {
                            combined *= x;
                        }
                    }
                    _ => keep.push(k),
                }
            }
            if let Some(i) = first {
                let span = self.module.span(keep[i]);
                keep[i] = self.module.add(Node::Num(combined), span);
            }
            kids = keep;
        }
        if kids.len() == 1 {
            self.module.nodes[id.0 as usize] = self.module.node(kids[0]);
            return;
        }
        let list = self.module.list(&kids);
        self.module.nodes[id.0 as usize] = if sum {
            Node::Sum(list)
        } else {
            Node::Prod(list)
        };
    }
}
