//! The C allocator's arenas under `surfcast serve`.
//!
//! glibc's malloc gives each thread that allocates an arena of its own (up to eight per core)
//! and keeps what a thread frees in that thread's arena. The server's connections fall on its
//! event-loop threads unevenly, and differently under each new load, so each arena grows to its
//! own thread's busiest share and the resident size creeps up load after load, although what the
//! server holds at once does not: 21.6 to 25.5 MB over four minutes of TLS loads with two
//! threads. Threads that share an arena pool their shares: with one arena the same loads took it
//! from 21.6 to 22.3 MB. The cost is the arena's lock, which glibc's per-thread cache keeps off
//! small allocations; one arena per [`THREADS_PER_ARENA`] threads bounds it on larger machines.

/// Serving threads per malloc arena.
const THREADS_PER_ARENA: usize = 8;

/// The arenas for `threads` serving threads: one per [`THREADS_PER_ARENA`], at least one.
pub(crate) fn for_threads(threads: usize) -> usize {
    threads.div_ceil(THREADS_PER_ARENA).max(1)
}

/// Caps glibc's malloc arenas at [`for_threads`]`(threads)`, before the serving threads start.
/// Left as it is where the environment sets the cap (`MALLOC_ARENA_MAX`, or `arena_max` in
/// `GLIBC_TUNABLES`), and on other C libraries.
pub(crate) fn share(threads: usize) {
    let tuned = std::env::var_os("MALLOC_ARENA_MAX").is_some()
        || std::env::var("GLIBC_TUNABLES").is_ok_and(|t| t.contains("glibc.malloc.arena_max"));
    if !tuned {
        set_arena_max(for_threads(threads));
    }
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn set_arena_max(arenas: usize) -> Option<usize> {
    let value = libc::c_int::try_from(arenas).ok()?;
    // SAFETY: mallopt takes two integers, touches only the allocator's own settings under its
    // lock, and may be called at any time; M_ARENA_MAX takes any positive count.
    let set = unsafe { libc::mallopt(libc::M_ARENA_MAX, value) };
    (set == 1).then_some(arenas)
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn set_arena_max(_arenas: usize) -> Option<usize> {
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_arena_per_eight_threads() {
        assert_eq!([1, 2, 8, 9, 16, 17].map(for_threads), [1, 1, 1, 2, 2, 3]);
        assert_eq!(for_threads(0), 1);
    }

    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn glibc_takes_the_cap() {
        assert_eq!(set_arena_max(2), Some(2));
    }
}
