//! Data parallelism (the only user of rayon): the thread pool, built once per render, and the two
//! parallel loops the renderer runs in it: bands of the image, and the flat/Gouraud tables.
//!
//! Both loops hand each call its own disjoint chunks of the output, so no result depends on the
//! thread count or on the order in which chunks run.

use rayon::prelude::*;

/// Why a thread pool could not be started.
pub type PoolError = rayon::ThreadPoolBuildError;

/// Runs `f` in a thread pool of `threads` workers (`None`: rayon's default, all cores); the loops
/// below run in that pool when `f` calls them.
pub fn in_pool<R: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> R + Send,
) -> Result<R, PoolError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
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
