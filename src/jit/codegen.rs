//! Machine code for a module's functions: the target, and Cranelift's code generation of the
//! functions [`translate`](super::translate) makes. Where a compilation has more than one
//! function and the process a second core, the JIT's helper thread compiles the functions
//! translation has handed over while translation goes on (the batch, the largest, is
//! translated first), then both threads take what is left, the largest first. A model whose
//! variables are functions of their own compiles in about two thirds of the time; a program
//! of one function (a batch that expands all its variables in its loop) is compiled on its
//! caller's thread alone.

use super::JitError;
use crate::util::crew::Crew;
use cranelift_codegen::Context;
use cranelift_codegen::control::ControlPlane;
use cranelift_codegen::isa::{OwnedTargetIsa, TargetIsa};
use cranelift_codegen::settings::{self, Configurable};
use cranelift_jit::{JITBuilder, JITModule};
use cranelift_module::{FuncId, Module, ModuleReloc, default_libcall_names};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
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
    static ISA: OnceLock<Result<OwnedTargetIsa, JitError>> = OnceLock::new();
    ISA.get_or_init(target_isa).clone()
}

pub(crate) fn new_module() -> Result<JITModule, JitError> {
    let mut jb = JITBuilder::with_isa(isa()?, default_libcall_names());
    jb.symbols(super::runtime::symbols());
    Ok(JITModule::new(jb))
}

fn target_isa() -> Result<OwnedTargetIsa, JitError> {
    let err = |e: &dyn std::fmt::Display| JitError::Target(e.to_string());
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

/// Whether compilations may use the helper thread ([`set_helper_thread`]).
static HELPER_ON: AtomicBool = AtomicBool::new(true);

/// Whether the functions of a compilation may be compiled on the JIT's helper thread too (by
/// default they may, where the process has two cores or more): off, every compilation runs
/// on its caller's thread alone, and no helper thread is started.
pub fn set_helper_thread(on: bool) {
    HELPER_ON.store(on, Ordering::Relaxed);
}

/// The JIT's helper thread (none with one core): one compilation at a time borrows it.
/// Compilations are seldom: it sleeps as soon as its job is done, leaving the core to
/// whatever runs next (a fit's evaluations, say).
fn helper() -> Option<&'static Mutex<Crew>> {
    static HELPER: OnceLock<Option<Mutex<Crew>>> = OnceLock::new();
    HELPER
        .get_or_init(|| {
            (crate::util::crew::cores() > 1)
                .then(|| Crew::spinning(1, std::time::Duration::ZERO))
                .filter(|crew| crew.len() == 1)
                .map(Mutex::new)
        })
        .as_ref()
}

/// The helper thread, unless another compilation holds it (or there is none).
fn borrow_helper() -> Option<std::sync::MutexGuard<'static, Crew>> {
    match helper()?.try_lock() {
        Ok(held) => Some(held),
        // A compilation that panicked held it: the helper is as good as before.
        Err(std::sync::TryLockError::Poisoned(p)) => Some(p.into_inner()),
        Err(std::sync::TryLockError::WouldBlock) => None,
    }
}

/// Runs `translate`, which posts each function it translates, while the helper thread (where
/// `functions`, how many it will post, is more than one) compiles those posted so far; then
/// compiles those left, the largest first, on both threads, and defines every function in
/// `module`: what `translate` gave, and how many bytes of machine code were made.
pub(crate) fn compile_while<R>(
    module: &mut JITModule,
    functions: usize,
    translate: impl FnOnce(&mut JITModule, &mut dyn FnMut(Pending)) -> Result<R, JitError>,
) -> Result<(R, usize), JitError> {
    let isa = isa()?;
    let shop = Shop::default();
    let mut ids = Vec::new();
    let mine = || {
        // Closed however translation ends (a panic included), so the helper stops.
        let closing = Closing(&shop);
        let r = translate(module, &mut |p| {
            ids.push(p.id);
            shop.post(p);
        });
        if r.is_err() {
            lock(&shop.waiting).clear();
        }
        drop(closing);
        shop.work(&*isa);
        r
    };
    let crew = (functions > 1 && HELPER_ON.load(Ordering::Relaxed))
        .then(borrow_helper)
        .flatten();
    let r = match &crew {
        // The helper may start late (a busy second core): what it has not taken by the
        // time this thread is done is done here.
        Some(crew) => {
            crew.run_unless_late(vec![Box::new(|| shop.work(&*isa))], mine)
                .0
        }
        None => mine(),
    };
    drop(crew);
    let r = r?;
    let mut done = std::mem::take(&mut *lock(&shop.done));
    done.sort_by_key(|d| d.0);
    let mut done = done.into_iter().peekable();
    let mut size = 0;
    for (k, id) in ids.into_iter().enumerate() {
        // A function with no code: the helper thread stopped while it had it (a panic
        // outside the code generator's, which `generate` makes an error).
        let code = match done.next_if(|d| d.0 == k) {
            Some((_, code)) => code,
            None => Err("the code generator stopped (it panicked)".into()),
        };
        let code = code.map_err(|e| {
            let name = module.declarations().get_function_decl(id).linkage_name(id);
            JitError::Codegen {
                function: name.to_string(),
                message: e,
            }
        })?;
        size += code.bytes.len();
        module
            .define_function_bytes(id, code.align, &code.bytes, &code.relocs)
            .map_err(|e| JitError::Module(e.to_string()))?;
    }
    Ok((r, size))
}

/// The functions of one compilation, from translation to machine code.
#[derive(Default)]
struct Shop {
    /// Posted and not yet taken, with the order of their posting.
    waiting: Mutex<Vec<(usize, Pending)>>,
    posted: AtomicUsize,
    /// No more will be posted.
    closed: AtomicBool,
    done: Mutex<Vec<(usize, Result<Code, String>)>>,
}

/// Closes its shop when dropped.
struct Closing<'a>(&'a Shop);

impl Drop for Closing<'_> {
    fn drop(&mut self) {
        self.0.closed.store(true, Ordering::Release);
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Shop {
    fn post(&self, p: Pending) {
        let mut waiting = lock(&self.waiting);
        let k = self.posted.load(Ordering::Relaxed);
        waiting.push((k, p));
        self.posted.store(k + 1, Ordering::Release);
    }

    /// The largest function waiting.
    fn take(&self) -> Option<(usize, Pending)> {
        let mut waiting = lock(&self.waiting);
        let size = |k: usize| waiting[k].1.ctx.func.dfg.num_insts();
        let largest = (0..waiting.len()).max_by_key(|&k| size(k))?;
        Some(waiting.swap_remove(largest))
    }

    /// Compiles what is posted, waiting for more until the shop is closed and nothing is left.
    fn work(&self, isa: &dyn TargetIsa) {
        loop {
            // Read before `take`: a function posted after it changes the count.
            let seen = self.posted.load(Ordering::Acquire);
            if let Some((k, mut p)) = self.take() {
                let code = generate(isa, &mut p);
                lock(&self.done).push((k, code));
                continue;
            }
            if self.closed.load(Ordering::Acquire) {
                // Every post came before the closing: one more look.
                if self.posted.load(Ordering::Acquire) == seen {
                    return;
                }
                continue;
            }
            // Translation hands a function over every few hundred microseconds at most;
            // past a short spin, the core is offered to other threads between looks.
            let mut spins = 0u32;
            while self.posted.load(Ordering::Acquire) == seen
                && !self.closed.load(Ordering::Acquire)
            {
                if spins < 4096 {
                    spins += 1;
                    std::hint::spin_loop();
                } else {
                    std::thread::yield_now();
                }
            }
        }
    }
}

/// One function's machine code, as `JITModule::define_function` makes it; a panic of the
/// code generator (a bug of Cranelift's or of the IR given to it) is an error of this
/// function's, on either thread, so that the compilation fails instead of the process.
fn generate(isa: &dyn TargetIsa, p: &mut Pending) -> Result<Code, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| generate_code(isa, p))).unwrap_or_else(
        |payload| {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            Err(format!("the code generator panicked: {what}"))
        },
    )
}

fn generate_code(isa: &dyn TargetIsa, p: &mut Pending) -> Result<Code, String> {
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
    fn a_translation_that_fails_fails_the_compilation() {
        let mut module = new_module().expect("a module");
        let err = compile_while(&mut module, 9, |module, post| -> Result<(), JitError> {
            for k in 0..4 {
                post(constant(module, k, false));
            }
            Err(JitError::Module("refused".into()))
        })
        .expect_err("refused");
        assert_eq!(err, JitError::Module("refused".into()));
    }

    /// The helper stops when translation panics (else this test never ends).
    #[test]
    fn a_translation_that_panics_lets_the_helper_go() {
        let mut module = new_module().expect("a module");
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            compile_while(&mut module, 9, |module, post| -> Result<(), JitError> {
                post(constant(module, 0, false));
                panic!("translation panics");
            })
        }));
        assert!(r.is_err());
        // The helper is still lent to compilations (another test may hold it a moment).
        if helper().is_some() {
            let t = std::time::Instant::now();
            while borrow_helper().is_none() {
                assert!(t.elapsed().as_secs() < 10, "the helper is gone");
                std::thread::yield_now();
            }
        }
    }

    /// A panic of the code generator on the caller's thread (here: a call of a function
    /// named in a way only Cranelift's own tests use, which the module cannot relocate)
    /// fails the compilation, naming the function, as it does on the helper thread.
    #[test]
    fn a_code_generator_that_panics_fails_the_compilation() {
        use cranelift_codegen::ir::{ExtFuncData, ExternalName, Signature};
        let mut module = new_module().expect("a module");
        let err = compile_while(&mut module, 1, |module, post| {
            let mut ctx = module.make_context();
            let id = module
                .declare_function("calls_a_test_name", Linkage::Local, &ctx.func.signature)
                .expect("declared");
            let sig = ctx
                .func
                .import_signature(Signature::new(module.target_config().default_call_conv));
            let callee = ctx.func.import_function(ExtFuncData {
                name: ExternalName::testcase("elsewhere"),
                signature: sig,
                colocated: false,
                patchable: false,
            });
            let mut fctx = FunctionBuilderContext::new();
            let mut b = FunctionBuilder::new(&mut ctx.func, &mut fctx);
            let entry = b.create_block();
            b.switch_to_block(entry);
            b.seal_block(entry);
            b.ins().call(callee, &[]);
            b.ins().return_(&[]);
            b.finalize(module.target_config());
            post(Pending { id, ctx });
            Ok(())
        })
        .expect_err("refused");
        assert!(
            err.to_string().contains("calls_a_test_name") && err.to_string().contains("panicked"),
            "{err}"
        );
    }

    #[test]
    fn every_function_is_defined_whichever_thread_compiles_it() {
        let mut module = new_module().expect("a module");
        let (ids, size) = compile_while(&mut module, 9, |module, post| {
            let mut ids = Vec::new();
            for k in 0..9 {
                let p = constant(module, k, false);
                ids.push(p.id);
                post(p);
            }
            Ok(ids)
        })
        .expect("compiles");
        assert!(size > 0, "machine code made");
        module.finalize_definitions().expect("finalised");
        for (k, id) in ids.into_iter().enumerate() {
            // SAFETY: defined above as `extern "C" fn() -> i64`.
            let f = unsafe {
                std::mem::transmute::<*const u8, extern "C" fn() -> i64>(
                    module.get_finalized_function(id),
                )
            };
            assert_eq!(f(), i64::try_from(k).unwrap());
        }
    }

    /// The verifier runs in debug builds only.
    #[cfg(debug_assertions)]
    #[test]
    fn a_function_that_fails_among_others_fails_the_compilation() {
        for bad in [0, 4, 8] {
            let mut module = new_module().expect("a module");
            let err = compile_while(&mut module, 9, |module, post| {
                for k in 0..9 {
                    post(constant(module, k, k == bad));
                }
                Ok(())
            })
            .expect_err("refused");
            assert!(err.to_string().contains(&format!("f{bad}")), "{err}");
        }
    }
}
