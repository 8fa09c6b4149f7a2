//! The Cranelift JIT: native code for the resolved IR, with the interpreter's exact semantics.
//!
//! Every `=`/`:` variable the outputs reach becomes one native function (its per-tick memo
//! lives in the calculator's memo table, so compiled and interpreted code share it), and every
//! output channel another; a batch has no function per output: the loop over its rows holds
//! every output's code inline (no call per output, one row's shared values computed once),
//! and its inputs may be uniforms, one value for every row ([`BatchOptions`]). Memory that
//! does not change during a call (the inputs, the numbers hosts set) is loaded as movable,
//! so that repeated loads merge. User functions are inlined at their call sites, with lazy,
//! cached arguments: each argument is computed at its first use, in the caller's context.
//! Library calls clear and check the error flag as calfunc.c does; `^`, `if` and `select` are
//! real branches. A recursive function is a native function of its own, called with its
//! arguments' values where they are silent (computing them first makes no difference); its
//! entry hands the call to the interpreter where a "depth level" warning or the recursion
//! limit is within reach. What cannot be compiled (a recursive call with an argument that is
//! not silent, a host library function inside a function body) is left to the interpreter,
//! for that definition only: its native function is a thunk into the interpreter. See
//! [`Compiled::fallbacks`].

mod codegen;
mod compiled;
mod runtime;
mod translate;

pub use codegen::set_helper_thread;
pub use compiled::{BatchError, BatchOptions, Compiled};

/// Why code could not be generated at all (what the program asks for that native code
/// cannot do is not an error: the interpreter runs it).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum JitError {
    /// This machine's code generator cannot be had or set up (Cranelift's words).
    Target(String),
    /// Cranelift's module refused a declaration, a definition or the final linking.
    Module(String),
    /// The code generator failed on a function, or its thread stopped.
    Codegen {
        /// The function's symbol.
        function: String,
        /// What went wrong.
        message: String,
    },
}

impl std::fmt::Display for JitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            JitError::Target(m) | JitError::Module(m) => write!(f, "JIT: {m}"),
            JitError::Codegen { function, message } => write!(f, "JIT: {function}: {message}"),
        }
    }
}

impl std::error::Error for JitError {}
