//! Blocks of samples shared among the threads of a crew, and the first failure among them.

use super::*;

/// What [`Staged::fold_outputs`] does with a block: its range of samples, the compiled
/// outputs, its samples' cosines, the reals whose derivatives are compiled, and its part of
/// the caller's output column (empty without one).
pub(super) type OutputsFn<'a, T> =
    dyn Fn(std::ops::Range<usize>, &[&[f64]], &[f64], &[usize], &mut [f64]) -> T + Sync + 'a;

/// A block worker's results and the samples at which it raised error flags; or the block
/// at which it failed, and why.
pub(super) type Worked<T> = Blocked<(Vec<T>, Vec<usize>)>;

/// The blocks of an evaluation, handed out to its threads: this thread's first block is the
/// first (its calculator meets row 0 first, as the interpreter would: a `:` constant that
/// reads a sample's channels is computed there), then each takes the next one free, so that
/// a thread held up on a busy machine leaves its share to the others. (The other threads'
/// copies meet whichever row comes, as Radiance's own first use of such a constant depends
/// on the order of its rays.)
pub(super) struct Blocks {
    count: usize,
    next: std::sync::atomic::AtomicUsize,
}

impl Blocks {
    pub(super) fn new(count: usize) -> Blocks {
        Blocks {
            count,
            next: std::sync::atomic::AtomicUsize::new(1),
        }
    }

    /// Worker `w`'s next block after `last` (none yet: its first), if any is left; worker 0
    /// runs on this thread.
    pub(super) fn take(&self, w: usize, last: Option<usize>) -> Option<usize> {
        let b = match (w, last) {
            (0, None) => 0,
            _ => self.next.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        };
        (b < self.count).then_some(b)
    }
}

/// A worker's result, or the block at which it failed and why.
pub(super) type Blocked<W> = Result<W, (usize, Fatal)>;

/// The workers' results, or the error of the first block that failed (blocks are taken in
/// increasing order, each thread stopping at its first failure, so every block before that
/// one was run: the same error whatever the threads), or of a thread that failed.
pub(super) fn first_failure<W>(worked: Vec<Result<Blocked<W>, Fatal>>) -> Result<Vec<W>, Fatal> {
    let mut out = Vec::with_capacity(worked.len());
    let mut failed: Option<(usize, Fatal)> = None;
    for w in worked {
        match w? {
            Ok(w) => out.push(w),
            Err((b, e)) => {
                if failed.as_ref().is_none_or(|f| b < f.0) {
                    failed = Some((b, e));
                }
            }
        }
    }
    match failed {
        Some((_, e)) => Err(e),
        None => Ok(out),
    }
}

/// The rows `range` of the columns `inputs` of `n` rows; uniforms and the columns the code
/// does not read (not `n` long) go whole.
pub(super) fn rows_of<'a>(
    inputs: &[&'a [f64]],
    n: usize,
    range: &std::ops::Range<usize>,
) -> Vec<&'a [f64]> {
    inputs
        .iter()
        .map(|&c| if c.len() == n { &c[range.clone()] } else { c })
        .collect()
}

pub(super) fn thread_failed() -> Fatal {
    Fatal::runtime("radcal: an evaluation thread failed")
}

/// [`Compiled::run_batch_into`] for the rows from `first` on, adding the rows at which an
/// error flag was raised to `flagged`.
pub(super) fn run_flagged(
    code: &Compiled,
    calc: &mut Calc,
    inputs: &[&[f64]],
    outputs: &mut [&mut [f64]],
    first: usize,
    flagged: &mut Vec<usize>,
) -> Result<(), Fatal> {
    calc.flag_rows.get_or_insert_with(Vec::new).clear();
    let r = code.run_batch_into(calc, inputs, outputs);
    if let Some(rows) = &calc.flag_rows {
        flagged.extend(rows.iter().map(|r| r + first));
    }
    r
}

/// Runs a batch over `inputs` into `outs`, a block of [`BLOCK_SAMPLES`] rows at a time, the blocks
/// taken in turn by the calculators in `calcs` (copies of one, see [`Calc::fork`]), the
/// first on this thread, each other on a thread of its own ([`on_threads`]). Each run is an
/// evaluation of its own: `:` constants computed at run time (from the reals, which change
/// between runs) are thawed first. Gives the rows at which an error flag was raised, in
/// increasing order.
pub(super) fn run_parallel(
    code: &Compiled,
    crew: Option<&Crew>,
    mut calcs: Vec<&mut Calc>,
    inputs: &[&[f64]],
    outs: &mut [Vec<f64>],
    n: usize,
    geometry: Option<&[Geometry]>,
) -> Result<Vec<usize>, Fatal> {
    for c in calcs.iter_mut() {
        c.thaw();
    }
    for o in outs.iter_mut() {
        if o.capacity() < n {
            // Fresh zeroed memory, not written here: each thread takes the page faults of
            // its own part as it writes it.
            *o = vec![0.0; n];
        } else {
            o.resize(n, 0.0);
        }
    }
    // Each block's part of every output column, for the thread that takes the block.
    let nblocks = n.div_ceil(BLOCK_SAMPLES);
    let mut parts: Vec<Vec<&mut [f64]>> = (0..nblocks).map(|_| Vec::new()).collect();
    for o in outs.iter_mut() {
        for (b, piece) in o[..n].chunks_mut(BLOCK_SAMPLES).enumerate() {
            parts[b].push(piece);
        }
    }
    let parts: Vec<std::sync::Mutex<Vec<&mut [f64]>>> =
        parts.into_iter().map(std::sync::Mutex::new).collect();
    if n < PARALLEL_ROWS {
        calcs.truncate(1);
    }
    let blocks = Blocks::new(nblocks);
    // A worker takes the next block free until none is left (a thread held up on a busy
    // machine leaves its share to the others, see `Blocks`); with `geometry`, the block's
    // columns are made as it is taken (they are not kept: the first columns of `inputs` are
    // not read).
    let work = |w: usize, calc: &mut Calc| -> Result<Vec<usize>, (usize, Fatal)> {
        let want: Vec<usize> = match geometry {
            Some(_) => (0..31).filter(|&k| code.reads(k)).collect(),
            None => Vec::new(),
        };
        let mut cols = vec![Vec::new(); 31];
        let mut flagged = Vec::new();
        let mut last = None;
        while let Some(b) = blocks.take(w, last) {
            last = Some(b);
            let Some(part) = parts.get(b) else {
                break;
            };
            let r = b * BLOCK_SAMPLES..((b + 1) * BLOCK_SAMPLES).min(n);
            let mut ins = rows_of(inputs, n, &r);
            if let Some(geo) = geometry {
                write_geometry(&mut cols, &geo[r.clone()], &want);
                for (k, c) in cols.iter().enumerate() {
                    if let Some(slot) = ins.get_mut(k) {
                        *slot = c;
                    }
                }
            }
            let mut o = part.lock().map_err(|_| (b, thread_failed()))?;
            run_flagged(code, calc, &ins, &mut o, r.start, &mut flagged).map_err(|e| (b, e))?;
        }
        Ok(flagged)
    };
    let results = on_threads(crew, calcs, &|w, calc| Ok(work(w, calc)));
    let mut flagged = Vec::new();
    for r in first_failure(results)? {
        flagged.extend(r);
    }
    // Rows in increasing order, whichever thread took their block.
    flagged.sort_unstable();
    Ok(flagged)
}

/// Runs `work` on each item (its index, the item): the first on this thread, each other on
/// a thread of its own; the results in item order (an error for a thread that failed).
pub(super) fn on_threads<I: Send, T: Send>(
    crew: Option<&Crew>,
    items: Vec<I>,
    work: &(dyn Fn(usize, I) -> Result<T, Fatal> + Sync),
) -> Vec<Result<T, Fatal>> {
    let failed = || Err(thread_failed());
    let mut items = items.into_iter().enumerate();
    let Some((_, first)) = items.next() else {
        return Vec::new();
    };
    let rest: Vec<(usize, I)> = items.collect();
    if let Some(crew) = crew.filter(|c| c.len() >= rest.len()) {
        // The crew's threads take the others (a job that panics leaves its result None).
        let mut outs: Vec<Option<Result<T, Fatal>>> = rest.iter().map(|_| None).collect();
        let jobs: Vec<Box<dyn FnOnce() + Send + '_>> = rest
            .into_iter()
            .zip(outs.iter_mut())
            .map(|((k, i), out)| -> Box<dyn FnOnce() + Send + '_> {
                Box::new(move || *out = Some(work(k, i)))
            })
            .collect();
        let mut all = vec![crew.run(jobs, || work(0, first))];
        all.extend(outs.into_iter().map(|o| o.unwrap_or_else(failed)));
        return all;
    }
    let items = rest.into_iter();
    std::thread::scope(|s| {
        let others: Vec<_> = items.map(|(k, i)| s.spawn(move || work(k, i))).collect();
        let mut out = vec![work(0, first)];
        out.extend(
            others
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| failed())),
        );
        out
    })
}
