//! A step allocates nothing once the world has warmed up: the buffers of the grid, the neighbour
//! lists and the scratch arrays are reused, so a long-running session does not touch the
//! allocator per step.
//!
//! A counting global allocator wraps the system one. It counts `alloc`, `alloc_zeroed` and
//! `realloc` while the global `COUNTING` flag is on, on the threads that run the steps only (the
//! test's rayon pool workers and the test thread itself), so the test harness's own threads do
//! not disturb the figure.
//!
//! To see where allocations come from, run with `PBF_ALLOC_BACKTRACES=<n>`: the first `n`
//! counted allocations capture a backtrace, printed in the failure message. Line numbers need
//! debug info, e.g.
//! `CARGO_PROFILE_RELEASE_DEBUG=line-tables-only PBF_ALLOC_BACKTRACES=8 cargo test --release --test allocation`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::backtrace::Backtrace;
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use pbf_sim::{Limits, Preset, World, WorldStatus};

// ---------------------------------------------------------------------------------------------
// The counting allocator
// ---------------------------------------------------------------------------------------------

/// The system allocator, counting while [`COUNTING`] is on.
struct CountingAllocator;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Whether allocations are counted now (on tracked threads).
static COUNTING: AtomicBool = AtomicBool::new(false);
/// Allocations counted (`alloc`, `alloc_zeroed`, `realloc`).
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
/// Bytes asked for by the counted allocations.
static BYTES: AtomicUsize = AtomicUsize::new(0);
/// How many of the first counted allocations capture a backtrace (`PBF_ALLOC_BACKTRACES`).
static BACKTRACE_LIMIT: AtomicUsize = AtomicUsize::new(0);
/// The captured backtraces, with the size asked for.
static BACKTRACES: Mutex<Vec<(usize, Backtrace)>> = Mutex::new(Vec::new());

thread_local! {
    /// Whether this thread's allocations count: set on the pool's workers and the test thread.
    static TRACKED: Cell<bool> = const { Cell::new(false) };
    /// Set while this thread captures a backtrace, so the capture's own allocations (and the
    /// allocator re-entered through them) are not counted.
    static IN_HOOK: Cell<bool> = const { Cell::new(false) };
}

fn flag(key: &'static std::thread::LocalKey<Cell<bool>>) -> bool {
    // `try_with`: a thread being torn down may still allocate; it is not tracked.
    key.try_with(Cell::get).unwrap_or(false)
}

fn set_flag(key: &'static std::thread::LocalKey<Cell<bool>>, value: bool) {
    let _ = key.try_with(|c| c.set(value));
}

/// Counts one allocation of `size` bytes if counting is on for this thread.
#[inline]
fn record(size: usize) {
    if !COUNTING.load(Ordering::Relaxed) || !flag(&TRACKED) || flag(&IN_HOOK) {
        return;
    }
    let index = ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    BYTES.fetch_add(size, Ordering::Relaxed);
    if index < BACKTRACE_LIMIT.load(Ordering::Relaxed) {
        set_flag(&IN_HOOK, true);
        let trace = Backtrace::force_capture();
        if let Ok(mut traces) = BACKTRACES.lock() {
            traces.push((size, trace));
        }
        set_flag(&IN_HOOK, false);
    }
}

// SAFETY: every call is forwarded unchanged to `System`; the counting touches only atomics,
// const-initialised thread-locals without destructors and (guarded against re-entry) a mutex.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        record(layout.size());
        // SAFETY: the caller's contract for `alloc` is passed on as is.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        record(layout.size());
        // SAFETY: the caller's contract for `alloc_zeroed` is passed on as is.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        record(new_size);
        // SAFETY: the caller's contract for `realloc` is passed on as is.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract for `dealloc` is passed on as is.
        unsafe { System.dealloc(ptr, layout) }
    }
}

// ---------------------------------------------------------------------------------------------
// The test
// ---------------------------------------------------------------------------------------------

/// `trace` without the frames' locations in the standard library's sources, and without the
/// frames below the test's call into the crate (the rayon worker loop, the thread start).
fn trimmed(trace: &str) -> String {
    let mut out = Vec::new();
    let mut in_crate = false;
    for line in trace.lines() {
        let at = line.trim_start().strip_prefix("at ").unwrap_or("");
        if at.starts_with("/rustc/") {
            continue;
        }
        out.push(line);
        if at.starts_with("./src/") || at.contains("/main/src/") {
            in_crate = true;
        } else if in_crate && at.contains("tests/allocation.rs") {
            out.push("  (rayon and thread frames left out)");
            break;
        }
    }
    out.join("\n")
}

const PARTICLES: usize = 4000;
const WARM_UP_STEPS: usize = 30;
const COUNTED_STEPS: usize = 30;
const THREADS: usize = 2;

#[test]
fn a_warmed_up_step_allocates_nothing() {
    let backtraces = std::env::var("PBF_ALLOC_BACKTRACES")
        .ok()
        .and_then(|n| n.parse::<usize>().ok())
        .unwrap_or(0);

    let (scene, params) = Preset::DamBreak
        .build(Some(PARTICLES))
        .expect("the preset builds");
    // With the viscosity solve on, so its buffers (pair coefficients, CG vectors, warm start)
    // are covered too; without it the step runs a subset of the same code.
    let params = pbf_sim::SimParams {
        viscosity: 19.0,
        ..params
    };
    let mut world = World::new(scene, params, &Limits::default()).expect("the world builds");
    // The pool exists (its threads started and tracked) before anything is counted.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(THREADS)
        .start_handler(|_| set_flag(&TRACKED, true))
        .build()
        .expect("a rayon pool of two threads");
    set_flag(&TRACKED, true);

    // Self-check: an allocation on each pool thread is seen.
    COUNTING.store(true, Ordering::SeqCst);
    pool.broadcast(|_| drop(std::hint::black_box(Box::new(0u64))));
    COUNTING.store(false, Ordering::SeqCst);
    let seen = ALLOCATIONS.swap(0, Ordering::SeqCst);
    BYTES.store(0, Ordering::SeqCst);
    assert!(
        seen >= THREADS,
        "the counter saw {seen} allocations for one on each of {THREADS} pool threads"
    );
    BACKTRACE_LIMIT.store(backtraces, Ordering::SeqCst);

    // Per-step counts, in an array: recording them must not allocate.
    let mut per_step = [0usize; COUNTED_STEPS];
    // One `install` around warm-up and counted steps alike: the steps run on a pool worker,
    // and nothing is injected into the pool from outside while counting.
    pool.install(|| {
        for _ in 0..WARM_UP_STEPS {
            world.step();
        }
        COUNTING.store(true, Ordering::SeqCst);
        for count in per_step.iter_mut() {
            let before = ALLOCATIONS.load(Ordering::SeqCst);
            world.step();
            *count = ALLOCATIONS.load(Ordering::SeqCst) - before;
        }
        COUNTING.store(false, Ordering::SeqCst);
    });

    assert_eq!(
        *world.status(),
        WorldStatus::Running,
        "the dam break should still run"
    );
    assert_eq!(world.step_count(), (WARM_UP_STEPS + COUNTED_STEPS) as u64);

    let total = ALLOCATIONS.load(Ordering::SeqCst);
    let bytes = BYTES.load(Ordering::SeqCst);
    let mut traces = String::new();
    for (k, (size, trace)) in BACKTRACES
        .lock()
        .expect("no panic held it")
        .iter()
        .enumerate()
    {
        let trace = trimmed(&trace.to_string());
        traces.push_str(&format!(
            "\n--- counted allocation {k} ({size} bytes):\n{trace}\n"
        ));
    }
    let hint = if traces.is_empty() {
        "; run with PBF_ALLOC_BACKTRACES=8 (and CARGO_PROFILE_RELEASE_DEBUG=line-tables-only) \
         to see where they come from"
    } else {
        ""
    };
    assert_eq!(
        total, 0,
        "{total} allocations ({bytes} bytes) over {COUNTED_STEPS} steps of {PARTICLES} \
         particles after {WARM_UP_STEPS} warm-up steps on {THREADS} threads; per step: \
         {per_step:?}{hint}{traces}"
    );
}
