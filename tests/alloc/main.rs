//! The steady-state step allocates nothing: observe → control → inner loop → physics, on the
//! bundled scenarios, counted by a counting global allocator in this test binary (its own
//! binary: a global allocator is per binary, and the integration tests run in parallel
//! threads that would count into a shared counter).
//!
//! "Steady state" is after the first second: Rapier's solver and the contact's buffers grow
//! to their working size on the first contact, once. What is counted is every heap
//! allocation (and reallocation) made by this thread while it steps; on failure the test
//! prints where the first few came from.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::{Cell, RefCell};
use std::path::Path;

use forcetrack_sim::runner::{StepOutcome, Stepper};
use forcetrack_sim::scenario::Scenario;

struct Counting;

thread_local! {
    static COUNT: Cell<u64> = const { Cell::new(0) };
    static TRACE: Cell<usize> = const { Cell::new(0) };
    static INSIDE: Cell<bool> = const { Cell::new(false) };
    static SITES: RefCell<Vec<String>> = const { RefCell::new(Vec::new()) };
}

fn note() {
    // The tracer's own allocations (capturing a backtrace) are not counted.
    if INSIDE.try_with(Cell::get).unwrap_or(true) {
        return;
    }
    let _ = COUNT.try_with(|c| c.set(c.get() + 1));
    // Where it came from, for the failure message (the capture allocates: not counted).
    let tracing = TRACE.try_with(Cell::get).unwrap_or(0) > 0;
    if tracing {
        INSIDE.with(|i| i.set(true));
        let bt = std::backtrace::Backtrace::force_capture().to_string();
        // The first frames with a location in this workspace, in Rapier or in parry.
        let lines: Vec<&str> = bt.lines().map(str::trim).collect();
        let frames: Vec<String> = lines
            .windows(2)
            .filter(|w| {
                w[1].starts_with("at ")
                    && !w[1].contains("tests/alloc")
                    && ["./crates/", "rapier", "parry"]
                        .iter()
                        .any(|p| w[1].contains(p))
            })
            .take(4)
            .map(|w| format!("  {} {}", w[0], w[1].rsplit('/').next().unwrap_or(w[1])))
            .collect();
        SITES.with(|s| s.borrow_mut().push(frames.join("\n")));
        TRACE.with(|t| t.set(t.get() - 1));
        INSIDE.with(|i| i.set(false));
    }
}

// SAFETY: defers every call to `System`, only counting (the workspace's unsafe exception for
// counting allocators, as in the CLI's main.rs).
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: the caller's contract is `System`'s.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count() -> u64 {
    COUNT.with(Cell::get)
}

/// Allocations per step over the steps after the first second, and where the first few
/// came from.
fn steady_allocations(scenario: &str) -> (u64, usize, Vec<String>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(scenario);
    let loaded = Scenario::load(&path).expect("bundled scenario loads");
    let mut stepper = Stepper::new(&loaded).expect("stepper");
    // FORCETRACK_ALLOC_WARM=T: warm up for T s instead of 1 s (to trace a later phase).
    let warm_s: f64 = std::env::var("FORCETRACK_ALLOC_WARM")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1.0);
    let warm = (warm_s / loaded.scenario().physics_dt).round() as usize;
    for _ in 0..warm {
        assert_eq!(
            stepper.step_physics(None).expect("step"),
            StepOutcome::Running
        );
    }
    SITES.with(|s| s.borrow_mut().clear());
    // FORCETRACK_ALLOC_TRACE=N: trace the first N (default 5).
    let trace = std::env::var("FORCETRACK_ALLOC_TRACE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    TRACE.with(|t| t.set(trace));
    let before = count();
    let mut steps = 0;
    loop {
        steps += 1;
        if stepper.step_physics(None).expect("step") != StepOutcome::Running {
            break;
        }
    }
    let n = count() - before;
    TRACE.with(|t| t.set(0));
    (n, steps, SITES.with(|s| s.borrow().clone()))
}

fn assert_allocation_free(scenario: &str) {
    let (n, steps, sites) = steady_allocations(scenario);
    assert!(
        n == 0,
        "{scenario}: {n} heap allocations in {steps} steady-state steps ({:.2} per step); the first from:\n{}",
        n as f64 / steps as f64,
        sites.join("\n--\n")
    );
}

#[test]
fn flat_wall_steps_allocate_nothing() {
    assert_allocation_free("assets/scenarios/fig06.toml");
}

#[test]
fn burr_and_stiffness_step_allocate_nothing() {
    assert_allocation_free("assets/scenarios/fig11.toml");
}
