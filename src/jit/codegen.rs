//! Machine code for a module's functions: the target, and Cranelift's code generation of the
//! functions [`translate`](super::translate) made, on this thread and, where the process has a
//! second core and no other compilation holds it, on the JIT's helper thread too (the largest
//! function first, each thread taking the next one left). A model whose variables are
//! functions of their own compiles in about half the time on two cores; a program of one
//! function (a batch whose variables are all expanded in its loop) is compiled on this thread
//! alone.

use super::JitError;
use crate::crew::Crew;
use cranelift_codegen::Context;
use cranelift_codegen::control::ControlPlane;
use cranelift_codegen::isa::{OwnedTargetIsa, TargetIsa};
use cranelift_codegen::settings::{self, Configurable};
use cranelift_jit::{JITBuilder, JITModule};
use cranelift_module::{FuncId, Module, ModuleReloc, default_libcall_names};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};

/// A function translated to Cranelift's IR, waiting for its machine code.
pub(crate) struct Pending {
    pub id: FuncId,
    pub ctx: Context,
}

/// A function's machine code, as the module takes it.
struct Code {
    align: u64,
    bytes: Vec<u8>,
    relocs: Vec<ModuleReloc>,
}

/// The target (CPU detection, flags), made once per process.
fn isa() -> Result<OwnedTargetIsa, JitError> {
    static ISA: OnceLock<Result<OwnedTargetIsa, String>> = OnceLock::new();
    ISA.get_or_init(|| target_isa().map_err(|e| e.0))
        .clone()
        .map_err(JitError)
}

pub(crate) fn new_module() -> Result<JITModule, JitError> {
    let mut jb = JITBuilder::with_isa(isa()?, default_libcall_names());
    jb.symbols(super::symbols());
    Ok(JITModule::new(jb))
}

fn target_isa() -> Result<OwnedTargetIsa, JitError> {
    let err = |e: &dyn std::fmt::Display| JitError(e.to_string());
    let mut flags = settings::builder();
    flags
        .set("use_colocated_libcalls", "false")
        .map_err(|e| err(&e))?;
    flags.set("is_pic", "false").map_err(|e| err(&e))?;
    flags.set("opt_level", "speed").map_err(|e| err(&e))?;
    // The IR is checked by the tests (debug builds); skipping the verifier saves a fifth of
    // the compile time in release builds.
    let verify = if cfg!(debug_assertions) {
        "true"
    } else {
        "false"
    };
    flags.set("enable_verifier", verify).map_err(|e| err(&e))?;
    cranelift_native::builder()
        .map_err(|e| err(&e))?
        .finish(settings::Flags::new(flags))
        .map_err(|e| err(&e))
}

/// The JIT's helper thread (none with one core): one compilation at a time borrows it.
/// Compilations are seldom: it sleeps as soon as its job is done, leaving the core to
/// whatever runs next (a fit's evaluations, say).
fn helper() -> Option<&'static Mutex<Crew>> {
    static HELPER: OnceLock<Option<Mutex<Crew>>> = OnceLock::new();
    HELPER
        .get_or_init(|| {
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            (cores > 1)
                .then(|| Crew::spinning(1, std::time::Duration::ZERO))
                .filter(|crew| crew.len() == 1)
                .map(Mutex::new)
        })
        .as_ref()
}

/// Generates the machine code of `pending` and defines each function in `module`.
pub(crate) fn define_all(module: &mut JITModule, pending: Vec<Pending>) -> Result<(), JitError> {
    let isa = isa()?;
    // The largest first, so that the last one a thread takes is small.
    let mut order: Vec<usize> = (0..pending.len()).collect();
    order.sort_by_key(|&k| std::cmp::Reverse(pending[k].ctx.func.dfg.num_insts()));
    type Job = (Pending, Option<Result<Code, String>>);
    let jobs: Vec<Mutex<Job>> = pending.into_iter().map(|p| Mutex::new((p, None))).collect();
    let next = AtomicUsize::new(0);
    let work = || {
        while let Some(&k) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
            let mut job = jobs[k].lock().unwrap_or_else(|e| e.into_inner());
            let (p, code) = &mut *job;
            *code = Some(generate(&*isa, p));
        }
    };
    let crew = (jobs.len() > 1)
        .then(helper)
        .flatten()
        .and_then(|h| h.try_lock().ok());
    match &crew {
        Some(crew) => crew.run(vec![Box::new(&work)], work),
        None => work(),
    }
    drop(crew);
    for job in jobs {
        let (p, code) = job.into_inner().unwrap_or_else(|e| e.into_inner());
        // A job the helper did not finish had a panic in the code generator.
        let code = code
            .unwrap_or_else(|| Err("the code generator stopped (it panicked)".into()))
            .map_err(|e| {
                let name = module
                    .declarations()
                    .get_function_decl(p.id)
                    .linkage_name(p.id);
                JitError(format!("{name}: {e}"))
            })?;
        module
            .define_function_bytes(p.id, code.align, &code.bytes, &code.relocs)
            .map_err(|e| JitError(e.to_string()))?;
    }
    Ok(())
}

/// One function's machine code, as `JITModule::define_function` makes it.
fn generate(isa: &dyn TargetIsa, p: &mut Pending) -> Result<Code, String> {
    let align = p
        .ctx
        .compile(isa, &mut ControlPlane::default())
        .map_err(|e| format!("{:?}\n{}", e.inner, e.func.display()))?
        .buffer
        .alignment;
    let code = p.ctx.compiled_code().ok_or("no code after compilation")?;
    let relocs = code
        .buffer
        .relocs()
        .iter()
        .map(|r| ModuleReloc::from_mach_reloc(r, &p.ctx.func, p.id))
        .collect();
    Ok(Code {
        align: u64::from(align),
        bytes: code.code_buffer().to_vec(),
        relocs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use cranelift_codegen::ir::{AbiParam, InstBuilder, types};
    use cranelift_frontend::{FunctionBuilder, FunctionBuilderContext};
    use cranelift_module::Linkage;

    /// `() -> i64` returning `k`, or (with `broken`) an f64 where the signature says i64,
    /// which the verifier refuses.
    fn constant(module: &mut JITModule, k: i64, broken: bool) -> Pending {
        let mut ctx = module.make_context();
        ctx.func.signature.returns.push(AbiParam::new(types::I64));
        let id = module
            .declare_function(&format!("f{k}"), Linkage::Local, &ctx.func.signature)
            .expect("declared");
        let mut fctx = FunctionBuilderContext::new();
        let mut b = FunctionBuilder::new(&mut ctx.func, &mut fctx);
        let entry = b.create_block();
        b.switch_to_block(entry);
        b.seal_block(entry);
        // Enough code that the two threads share the work.
        let mut v = b.ins().iconst(types::I64, k);
        for _ in 0..200 {
            let one = b.ins().iconst(types::I64, 1);
            v = b.ins().imul(v, one);
        }
        let r = if broken { b.ins().f64const(0.0) } else { v };
        b.ins().return_(&[r]);
        b.finalize(module.target_config());
        Pending { id, ctx }
    }

    #[test]
    fn every_function_is_defined_whichever_thread_compiles_it() {
        let mut module = new_module().expect("a module");
        let pending: Vec<Pending> = (0..9).map(|k| constant(&mut module, k, false)).collect();
        let ids: Vec<FuncId> = pending.iter().map(|p| p.id).collect();
        define_all(&mut module, pending).expect("compiles");
        module.finalize_definitions().expect("finalised");
        for (k, id) in ids.into_iter().enumerate() {
            // SAFETY: defined above as `extern "C" fn() -> i64`.
            let f = unsafe {
                std::mem::transmute::<*const u8, extern "C" fn() -> i64>(
                    module.get_finalized_function(id),
                )
            };
            assert_eq!(f(), k as i64);
        }
    }

    /// The verifier runs in debug builds only.
    #[cfg(debug_assertions)]
    #[test]
    fn a_function_that_fails_among_others_fails_the_compilation() {
        for bad in [0, 4, 8] {
            let mut module = new_module().expect("a module");
            let pending = (0..9).map(|k| constant(&mut module, k, k == bad)).collect();
            let err = define_all(&mut module, pending).expect_err("refused");
            assert!(err.0.contains(&format!("f{bad}")), "{err}");
        }
    }
}
