//! Data parallelism (the only user of rayon): the thread pool, built once per render, and the two
//! parallel loops the renderer runs in it: bands of the image, and the flat/Gouraud tables.
//!
//! Every pool is bounded: a render's pool has [`thread_count`] workers, and [`bound_pools`] (called
//! once at the start of a command) sets `RAYON_NUM_THREADS` to the same count, which rayon's global
//! pool (the BVH build's) and the pools that libraries build for themselves (the EXR reader's and
//! writer's) read. Nothing the environment says raises a pool past [`MAX_THREADS`]:
//! `RAYON_NUM_THREADS=8000` lowers nothing and starts no 8000 threads.
//!
//! Both loops hand each call its own disjoint chunks of the output, so no result depends on the
//! thread count or on the order in which chunks run.

use rayon::prelude::*;

/// Why a thread pool could not be started.
pub type PoolError = rayon::ThreadPoolBuildError;

/// The most workers any thread pool of phongrt's has (`--threads` above it is refused).
pub const MAX_THREADS: usize = 1024;

/// How many workers a pool for `threads` (`--threads`) gets: that number, or by default the CPUs this
/// process may run on (its affinity mask and cgroup CPU quota, as `std::thread::available_parallelism`
/// reports them), lowered by `RAYON_NUM_THREADS` when that is a smaller positive number (it never
/// raises it); always in `1..=MAX_THREADS`.
pub fn thread_count(threads: Option<usize>) -> usize {
    let n = threads.unwrap_or_else(|| {
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let env = std::env::var("RAYON_NUM_THREADS")
            .ok()
            .and_then(|v| v.trim().parse::<usize>().ok())
            .filter(|&n| n > 0);
        env.map_or(cpus, |e| e.min(cpus))
    });
    n.clamp(1, MAX_THREADS)
}

/// Bounds every thread pool of the process to [`thread_count`]`(threads)` workers by setting
/// `RAYON_NUM_THREADS` to that count: rayon's global pool (built on first use, by the BVH build) and
/// the pools that libraries build themselves (the EXR reader's and writer's) read it. A `threads`
/// outside `1..=MAX_THREADS` counts as none (the command refuses it afterwards). Call it at the start
/// of a command, before any other thread exists.
pub fn bound_pools(threads: Option<usize>) {
    let threads = threads.filter(|n| (1..=MAX_THREADS).contains(n));
    let n = thread_count(threads);
    // SAFETY: called at the start of a command, before this process starts any other thread, so
    // nothing reads the environment concurrently.
    unsafe { std::env::set_var("RAYON_NUM_THREADS", n.to_string()) };
}

/// Runs `f` in a thread pool of [`thread_count`]`(threads)` workers; the loops below run in that
/// pool when `f` calls them.
pub fn in_pool<R: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> R + Send,
) -> Result<R, PoolError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(thread_count(threads))
        .build()?;
    Ok(pool.install(f))
}

/// Calls `f(i, a_i, b_i)` in parallel for the `i`-th `a_chunk`-long piece of `a` and the `i`-th
/// `b_chunk`-long piece of `b` (as many calls as the shorter of the two has pieces).
pub fn for_each_chunk_pair<A: Send, B: Send>(
    a: &mut [A],
    a_chunk: usize,
    b: &mut [B],
    b_chunk: usize,
    f: impl Fn(usize, &mut [A], &mut [B]) + Sync + Send,
) {
    a.par_chunks_mut(a_chunk)
        .zip(b.par_chunks_mut(b_chunk))
        .enumerate()
        .for_each(|(i, (a_i, b_i))| f(i, a_i, b_i));
}

/// Calls `f(out_i, &items[i])` in parallel for the `i`-th `chunk`-long piece of `out`.
pub fn for_each_chunk<T: Send, U: Sync>(
    out: &mut [T],
    chunk: usize,
    items: &[U],
    f: impl Fn(&mut [T], &U) + Sync + Send,
) {
    out.par_chunks_mut(chunk)
        .zip(items.par_iter())
        .for_each(|(out_i, item)| f(out_i, item));
}
