//! The envs of a `VecSim` ([`Env`], what a call does to one: [`Action`], [`apply`]) and the
//! threads it steps them on: the calling thread and `threads − 1` persistent workers,
//! each owning a contiguous share of the envs, handed each call's actions through atomics.
//!
//! A worker spins (then parks) between calls rather than sleeping at once: a call is one
//! control period of a few envs (~100 µs), and a pool that puts its threads to sleep pays a
//! wake-up on each side of every call (tens of µs on a VM), a third of what the second
//! thread gains. The spin is bounded ([`SPINS`]); a parked worker is unparked by the next
//! call. The calling thread steps its own share meanwhile, so no thread waits on a wake-up
//! before working.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use forcetrack_sim::SimError;
use forcetrack_sim::runner::Stepper;

use crate::model::{ModelInner, periods};

/// One environment: its loop, its seed, the episodes it has begun.
pub(crate) struct Env {
    pub(crate) stepper: Stepper,
    pub(crate) seed: Option<u64>,
}

/// SplitMix64's output function: the next episode's sensor seed from the last.
fn next_seed(s: u64) -> u64 {
    let mut z = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What one call does to one environment.
#[derive(Clone, Copy)]
pub(crate) struct Action {
    /// Step it (else leave it as it is).
    pub(crate) step: bool,
    /// Reset it instead of stepping it: the auto-reset of an ended run.
    pub(crate) reset: bool,
    /// The offsets `x_dc` for its periods (else the built-in controller's).
    pub(crate) offset: Option<[f64; 3]>,
    /// The force axis's target stiffness and damping, set first.
    pub(crate) impedance: Option<(f64, f64)>,
}

/// `a` applied to `env`: a reset (with the next seed), or `n` periods of a run that goes on.
pub(crate) fn apply(
    model: &ModelInner,
    env: &mut Env,
    a: Action,
    n: usize,
) -> forcetrack_sim::Result<()> {
    if a.reset {
        let scenario = model.loaded.scenario();
        let last = env.seed.unwrap_or(if scenario.sensor.seed == 0 {
            scenario.seed
        } else {
            scenario.sensor.seed
        });
        env.seed = Some(next_seed(last));
        env.stepper = model.fresh(env.seed)?;
        return Ok(());
    }
    if !a.step || env.stepper.done() {
        return Ok(());
    }
    if let Some((k, b)) = a.impedance {
        env.stepper.set_force_impedance(k, b)?;
    }
    periods(&mut env.stepper, n, a.offset)
}

/// Spin iterations a worker waits for the next call before it parks (~1 ms).
const SPINS: u32 = 1 << 16;

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// What the calling thread and one worker share.
struct Shared {
    model: Arc<ModelInner>,
    envs: Mutex<Vec<Env>>,
    /// Calls handed over (the worker runs the job when it passes `done`).
    epoch: AtomicU64,
    /// Calls finished.
    done: AtomicU64,
    job: Mutex<Option<(Vec<Action>, usize)>>,
    result: Mutex<forcetrack_sim::Result<()>>,
    stop: AtomicBool,
}

struct Worker {
    shared: Arc<Shared>,
    len: usize,
    thread: Option<JoinHandle<()>>,
}

/// The worker's loop: wait for a call (spinning, then parked), run it on its envs.
fn serve(w: &Shared) {
    let mut seen = 0;
    loop {
        let mut spins = 0;
        let epoch = loop {
            let e = w.epoch.load(Ordering::Acquire);
            if e != seen {
                break e;
            }
            if w.stop.load(Ordering::Acquire) {
                return;
            }
            if spins < SPINS {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::park_timeout(Duration::from_millis(10));
            }
        };
        seen = epoch;
        let job = lock(&w.job).take();
        // A panic would leave the caller waiting for `done`: it is this call's error instead.
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match job {
            Some((actions, n)) => lock(&w.envs)
                .iter_mut()
                .zip(&actions)
                .try_for_each(|(env, a)| apply(&w.model, env, *a, n)),
            None => Ok(()),
        }))
        .unwrap_or_else(|_| {
            Err(SimError::Invalid {
                name: "VecSim".into(),
                message: "a worker thread panicked; its envs are in an unknown state".into(),
            })
        });
        *lock(&w.result) = r;
        w.done.store(epoch, Ordering::Release);
    }
}

/// The envs, split between the calling thread and the workers.
pub(crate) struct Gang {
    model: Arc<ModelInner>,
    main: Vec<Env>,
    workers: Vec<Worker>,
}

impl Gang {
    /// `envs` on `threads` threads (the caller one of them): contiguous shares, the first
    /// ones a env longer where they do not divide.
    pub(crate) fn new(
        model: Arc<ModelInner>,
        mut envs: Vec<Env>,
        threads: usize,
    ) -> std::io::Result<Self> {
        let threads = threads.clamp(1, envs.len().max(1));
        let (base, extra) = (envs.len() / threads, envs.len() % threads);
        let sizes: Vec<usize> = (0..threads)
            .map(|t| base + usize::from(t < extra))
            .collect();
        let mut rest = envs.split_off(sizes[0]);
        let mut workers = Vec::with_capacity(threads - 1);
        for &len in &sizes[1..] {
            let tail = rest.split_off(len);
            let shared = Arc::new(Shared {
                model: Arc::clone(&model),
                envs: Mutex::new(std::mem::replace(&mut rest, tail)),
                epoch: AtomicU64::new(0),
                done: AtomicU64::new(0),
                job: Mutex::new(None),
                result: Mutex::new(Ok(())),
                stop: AtomicBool::new(false),
            });
            let s = Arc::clone(&shared);
            let thread = std::thread::Builder::new()
                .name("forcetrack-vecsim".into())
                .spawn(move || serve(&s))?;
            workers.push(Worker {
                shared,
                len,
                thread: Some(thread),
            });
        }
        Ok(Self {
            model,
            main: envs,
            workers,
        })
    }

    /// The threads a call runs on.
    pub(crate) fn threads(&self) -> usize {
        1 + self.workers.len()
    }

    /// The number of envs.
    pub(crate) fn len(&self) -> usize {
        self.main.len() + self.workers.iter().map(|w| w.len).sum::<usize>()
    }

    /// `f(i, env)` for every env in order (between calls: the workers are idle).
    pub(crate) fn for_each(&self, mut f: impl FnMut(usize, &Env)) {
        let mut i = 0;
        for env in &self.main {
            f(i, env);
            i += 1;
        }
        for w in &self.workers {
            for env in lock(&w.shared.envs).iter() {
                f(i, env);
                i += 1;
            }
        }
    }

    /// `f(i, env)` for every env in order, mutably, on the calling thread; the first error.
    pub(crate) fn for_each_mut<E>(
        &mut self,
        mut f: impl FnMut(usize, &mut Env) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut i = 0;
        for env in &mut self.main {
            f(i, env)?;
            i += 1;
        }
        for w in &self.workers {
            for env in lock(&w.shared.envs).iter_mut() {
                f(i, env)?;
                i += 1;
            }
        }
        Ok(())
    }

    /// `actions[i]` applied to env `i` (`n` periods), every share on its thread; returns
    /// when all are done, with the first error.
    pub(crate) fn run(&mut self, actions: &[Action], n: usize) -> forcetrack_sim::Result<()> {
        let mut start = self.main.len();
        let mut epochs = Vec::with_capacity(self.workers.len());
        for w in &self.workers {
            *lock(&w.shared.job) = Some((actions[start..start + w.len].to_vec(), n));
            start += w.len;
            epochs.push(w.shared.epoch.fetch_add(1, Ordering::AcqRel) + 1);
            if let Some(t) = &w.thread {
                t.thread().unpark();
            }
        }
        let model = &*self.model;
        let mine = self
            .main
            .iter_mut()
            .zip(actions)
            .try_for_each(|(env, a)| apply(model, env, *a, n));
        let mut first = mine;
        for (w, epoch) in self.workers.iter().zip(epochs) {
            let mut spins = 0u32;
            while w.shared.done.load(Ordering::Acquire) != epoch {
                if spins < SPINS {
                    spins += 1;
                    std::hint::spin_loop();
                } else {
                    std::thread::yield_now();
                }
            }
            let r = std::mem::replace(&mut *lock(&w.shared.result), Ok(()));
            if first.is_ok() {
                first = r;
            }
        }
        first
    }
}

impl Drop for Gang {
    fn drop(&mut self) {
        for w in &mut self.workers {
            w.shared.stop.store(true, Ordering::Release);
            if let Some(t) = w.thread.take() {
                t.thread().unpark();
                // A worker that panicked has nothing left to clean up.
                let _ = t.join();
            }
        }
    }
}
