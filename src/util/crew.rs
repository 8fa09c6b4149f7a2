//! Threads kept for a run of parallel evaluations ([`Crew`]): each evaluation hands them its
//! jobs and does its own share, instead of starting threads and waiting for them to end. On
//! a virtual machine that start and end cost about a sixth of a fit's evaluation (timed by
//! hand: a thread started some 50 µs late and took as long to end); a crew's thread waits a
//! little for the next job by spinning, then sleeps.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// How long a crew's thread spins for its next job before it sleeps: longer than the work
/// between two evaluations of a fit, short enough not to keep a core from others for long.
const SPIN: Duration = Duration::from_micros(300);

/// How many threads the system can run at once (asked once: asking reads its files).
pub fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// A job with its lifetime taken away: [`Crew::run`] waits for it to end before the data
/// it borrows can go.
type Job = Box<dyn FnOnce() + Send + 'static>;

/// One thread's mailbox.
struct Slot {
    /// The job posted and not yet taken; `quit` asks the thread to end.
    job: Mutex<Option<Job>>,
    wake: Condvar,
    quit: AtomicBool,
    /// How many jobs were posted, and how many ended (a panic in one included).
    posted: AtomicU64,
    ended: AtomicU64,
    /// Where a waiting owner sleeps until `ended` catches up.
    done: Mutex<()>,
    finished: Condvar,
    /// How long the thread spins for its next job before it sleeps.
    spin: Duration,
}

/// Threads that take jobs from their owner (see the module's documentation). One owner
/// at a time: a crew is not shared between threads (not `Sync`).
pub struct Crew {
    /// One per thread (the threads are detached: they end when asked to, see `Drop`).
    slots: Vec<Arc<Slot>>,
    not_sync: std::marker::PhantomData<std::cell::Cell<()>>,
}

impl std::fmt::Debug for Crew {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Crew")
            .field("threads", &self.slots.len())
            .finish()
    }
}

impl Crew {
    /// A crew of `n` threads (fewer if the system will not start them), with the platform's
    /// stack for a thread (the tests'; evaluations size theirs, see [`Crew::with_stack`]).
    #[cfg(test)]
    pub fn new(n: usize) -> Crew {
        Crew::spinning(n, SPIN)
    }

    /// A crew of `n` threads that spin `spin` for their next job before they sleep (a
    /// crew whose jobs come seldom need not keep a core from others: zero).
    pub fn spinning(n: usize, spin: Duration) -> Crew {
        Crew::start(n, spin, None)
    }

    /// A crew of `n` threads with stacks of `stack` bytes (for evaluations as deep as the
    /// caller's thread allows).
    pub fn with_stack(n: usize, stack: usize) -> Crew {
        Crew::start(n, SPIN, Some(stack))
    }

    fn start(n: usize, spin: Duration, stack: Option<usize>) -> Crew {
        let mut crew = Crew {
            slots: Vec::new(),
            not_sync: std::marker::PhantomData,
        };
        for k in 0..n {
            let slot = Arc::new(Slot {
                job: Mutex::new(None),
                wake: Condvar::new(),
                quit: AtomicBool::new(false),
                posted: AtomicU64::new(0),
                ended: AtomicU64::new(0),
                done: Mutex::new(()),
                finished: Condvar::new(),
                spin,
            });
            let mine = Arc::clone(&slot);
            let mut builder = std::thread::Builder::new().name(format!("radcal-crew-{k}"));
            if let Some(bytes) = stack {
                builder = builder.stack_size(bytes);
            }
            let started = builder.spawn(move || serve(&mine));
            match started {
                Ok(_) => crew.slots.push(slot),
                Err(_) => break,
            }
        }
        crew
    }

    /// How many threads the crew has.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Runs `jobs` on the crew's threads (one each; at most [`Crew::len`]) while this thread
    /// runs `mine`; returns `mine`'s result once every job has ended. A job that panics
    /// just ends (its caller sees what it did not write).
    pub fn run<'a, R>(
        &self,
        jobs: Vec<Box<dyn FnOnce() + Send + 'a>>,
        mine: impl FnOnce() -> R,
    ) -> R {
        self.share(jobs, mine, false).0
    }

    /// Like [`Crew::run`], except that a job whose thread has not started it by the time
    /// `mine` is done is taken back, not run: on a busy machine a thread may start long
    /// after its job was posted, and waiting for it would cost more than the job. Says, for
    /// each job, whether it ran (a job taken back must be done by the caller, if at all).
    pub fn run_unless_late<'a, R>(
        &self,
        jobs: Vec<Box<dyn FnOnce() + Send + 'a>>,
        mine: impl FnOnce() -> R,
    ) -> (R, Vec<bool>) {
        self.share(jobs, mine, true)
    }

    fn share<'a, R>(
        &self,
        jobs: Vec<Box<dyn FnOnce() + Send + 'a>>,
        mine: impl FnOnce() -> R,
        take_back: bool,
    ) -> (R, Vec<bool>) {
        assert!(
            jobs.len() <= self.slots.len(),
            "more jobs than the crew's threads"
        );
        // Waits for the jobs posted so far and not taken back, whatever happens next
        // (`mine` panics, say): no job outlives what it borrows.
        struct Wait<'c> {
            slots: &'c [Arc<Slot>],
            /// Per job posted: whether it may still run (not taken back).
            live: Vec<bool>,
        }
        impl Drop for Wait<'_> {
            fn drop(&mut self) {
                for (slot, &live) in self.slots.iter().zip(&self.live) {
                    if live {
                        wait_for(slot);
                    }
                }
            }
        }
        let mut wait = Wait {
            slots: &self.slots,
            live: Vec::with_capacity(jobs.len()),
        };
        for (slot, job) in self.slots.iter().zip(jobs) {
            // SAFETY: the job is only lifted to 'static to cross into the thread; `wait`
            // does not let this function return (or unwind) before the job has ended or
            // has been taken back from the slot unstarted, so nothing it borrows ('a) goes
            // while it can run.
            let job: Job =
                unsafe { std::mem::transmute::<Box<dyn FnOnce() + Send + 'a>, Job>(job) };
            let mut held = slot.job.lock().unwrap_or_else(|e| e.into_inner());
            *held = Some(job);
            slot.posted.fetch_add(1, Ordering::Release);
            wait.live.push(true);
            drop(held);
            slot.wake.notify_one();
        }
        let r = mine();
        if take_back {
            for (slot, live) in self.slots.iter().zip(&mut wait.live) {
                // Under the lock the thread takes its job with: either it has it, or it
                // never will (it finds the slot empty, and just counts the post).
                let job = slot.job.lock().unwrap_or_else(|e| e.into_inner()).take();
                if job.is_some() {
                    *live = false;
                }
                drop(job);
            }
        }
        let ran = wait.live.clone();
        drop(wait);
        (r, ran)
    }
}

/// Until the jobs posted to `slot` have ended: spinning a little, then sleeping.
fn wait_for(slot: &Slot) {
    let want = slot.posted.load(Ordering::Acquire);
    let t = Instant::now();
    while slot.ended.load(Ordering::Acquire) < want {
        if t.elapsed() < SPIN {
            std::hint::spin_loop();
            continue;
        }
        let held = slot.done.lock().unwrap_or_else(|e| e.into_inner());
        if slot.ended.load(Ordering::Acquire) < want {
            // A timeout in case a wake-up is missed between the test and the wait.
            let _ = slot.finished.wait_timeout(held, Duration::from_millis(1));
        }
    }
}

/// A crew thread's life: take each job posted (spinning a little for it, then sleeping),
/// run it, say it ended; until asked to quit.
fn serve(slot: &Slot) {
    let mut taken = 0u64;
    loop {
        let t = Instant::now();
        while slot.posted.load(Ordering::Acquire) == taken && !slot.quit.load(Ordering::Acquire) {
            if t.elapsed() < slot.spin {
                std::hint::spin_loop();
                continue;
            }
            let held = slot.job.lock().unwrap_or_else(|e| e.into_inner());
            if slot.posted.load(Ordering::Acquire) == taken && !slot.quit.load(Ordering::Acquire) {
                // (Posts and quits are made under this lock: no wake-up is missed; the
                // timeout is a safety net.)
                let _ = slot.wake.wait_timeout(held, Duration::from_secs(1));
            }
        }
        if slot.quit.load(Ordering::Acquire) {
            return;
        }
        let job = slot.job.lock().unwrap_or_else(|e| e.into_inner()).take();
        taken += 1;
        if let Some(job) = job
            && let Err(payload) = catch_unwind(AssertUnwindSafe(job))
        {
            // Even a payload that panics as it goes must not end the thread.
            let _ = catch_unwind(AssertUnwindSafe(move || drop(payload)));
        }
        let held = slot.done.lock().unwrap_or_else(|e| e.into_inner());
        slot.ended.store(taken, Ordering::Release);
        drop(held);
        slot.finished.notify_all();
    }
}

impl Drop for Crew {
    /// Asks the threads to end, without waiting for them (they hold nothing of the owner's:
    /// no job is running once the owner can drop the crew).
    fn drop(&mut self) {
        for slot in &self.slots {
            let held = slot.job.lock().unwrap_or_else(|e| e.into_inner());
            slot.quit.store(true, Ordering::Release);
            drop(held);
            slot.wake.notify_one();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jobs_run_on_the_crew_and_borrow_the_callers_data() {
        let crew = Crew::new(2);
        assert_eq!(crew.len(), 2);
        for round in 0..200u64 {
            let data: Vec<u64> = (0..1000).map(|k| k * round).collect();
            let mut parts = vec![0u64; 3];
            let (a, rest) = parts.split_at_mut(1);
            let (b, c) = rest.split_at_mut(1);
            let data = &data;
            let jobs: Vec<Box<dyn FnOnce() + Send + '_>> = vec![
                Box::new(move || b[0] = data[..500].iter().sum()),
                Box::new(move || c[0] = data[500..].iter().sum()),
            ];
            crew.run(jobs, || a[0] = data.len() as u64);
            // Sleeps between some rounds: the threads wake from sleep too.
            if round % 50 == 0 {
                std::thread::sleep(Duration::from_millis(2));
            }
            assert_eq!(
                parts,
                vec![
                    1000,
                    (0..500).sum::<u64>() * round,
                    (500..1000).sum::<u64>() * round
                ]
            );
        }
    }

    /// A job either ran, and is said to have, or was taken back unstarted: never both, never
    /// neither; and the crew goes on serving after jobs taken back. (A sleeping thread with
    /// no spin is often late; one spinning is not.)
    #[test]
    fn a_late_job_is_taken_back_and_said_not_to_have_run() {
        for spin in [Duration::ZERO, SPIN] {
            let crew = Crew::spinning(1, spin);
            let mut taken_back = 0;
            for round in 0..500 {
                let mut runs = 0;
                let jobs: Vec<Box<dyn FnOnce() + Send + '_>> = vec![Box::new(|| runs += 1)];
                let (mine, ran) = crew.run_unless_late(jobs, || round);
                assert_eq!(mine, round);
                assert_eq!(ran, vec![runs == 1], "round {round}: ran {runs} times");
                taken_back += usize::from(!ran[0]);
                if round % 100 == 0 {
                    // A job that must run, between ones that may not.
                    let mut done = false;
                    crew.run(vec![Box::new(|| done = true)], || ());
                    assert!(done);
                }
            }
            eprintln!("spin {spin:?}: {taken_back} of 500 taken back");
        }
    }

    #[test]
    fn run_waits_for_its_jobs_even_when_its_own_share_panics() {
        let crew = Crew::new(1);
        let mut wrote = false;
        let r = catch_unwind(AssertUnwindSafe(|| {
            let jobs: Vec<Box<dyn FnOnce() + Send + '_>> = vec![Box::new(|| {
                std::thread::sleep(Duration::from_millis(20));
                wrote = true;
            })];
            crew.run(jobs, || panic!("the caller's share fails"));
        }));
        assert!(r.is_err());
        assert!(wrote, "run returned before its job ended");
    }

    #[test]
    fn a_job_that_panics_ends_and_the_crew_goes_on() {
        let crew = Crew::new(1);
        let mut got = None;
        let jobs: Vec<Box<dyn FnOnce() + Send + '_>> = vec![Box::new(|| panic!("a job fails"))];
        crew.run(jobs, || ());
        let jobs: Vec<Box<dyn FnOnce() + Send + '_>> = vec![Box::new(|| got = Some(7))];
        crew.run(jobs, || ());
        assert_eq!(got, Some(7));
    }
}
