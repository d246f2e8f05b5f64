//! The one cancellation registry: the interrupted flag and the child processes to stop.
//!
//! A signal (Ctrl-C, SIGTERM, SIGHUP) only *asks* the process to stop: the handler sets the
//! flag and forwards SIGTERM to the registered children's process groups. The work notices the
//! flag at its next [`check`] (every episode, chunk batch, stage, trainer poll and just before
//! every commit), returns [`Error::Interrupted`], and unwinds normally, so staging directories
//! are removed by their owners on the main thread and nothing half-written is ever renamed into
//! place. The binary exits 130 whenever the flag is set, even if the output had been committed
//! by the time the work noticed. A second signal exits at once; whatever it leaves behind is a
//! stale staging sibling that the next run removes (`fsutil`).

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};

use crate::error::{Error, Result};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static SIGNALS: AtomicUsize = AtomicUsize::new(0);
/// Process groups of running child processes (external trainers), signalled on interrupt.
/// Fixed slots of atomics (0 = free) because the signal handler may not take a lock.
static CHILDREN: [AtomicU32; 16] = [const { AtomicU32::new(0) }; 16];

/// Install the handler for SIGINT, SIGTERM and SIGHUP (once, from the binary). The handler
/// runs in the signal's context and does only async-signal-safe things: it sets the flag
/// before the interrupted system call returns, so no code after it can miss the stop.
pub fn install() {
    #[cfg(unix)]
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        // SAFETY: a zeroed sigaction with a plain handler; `on_signal` is async-signal-safe.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as *const () as libc::sighandler_t;
            sa.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

#[cfg(unix)]
extern "C" fn on_signal(_sig: libc::c_int) {
    if SIGNALS.fetch_add(1, Ordering::SeqCst) > 0 {
        // The user insists: leave now; the next run removes the staging leftovers.
        let msg = b"momo-data: interrupted again; exiting without cleanup\n";
        // SAFETY: write(2) and _exit(2) are async-signal-safe.
        unsafe {
            libc::write(2, msg.as_ptr().cast(), msg.len());
            libc::_exit(130);
        }
    }
    request();
}

/// Have the kernel send this process SIGTERM when its parent dies (Linux `PR_SET_PDEATHSIG`;
/// a no-op elsewhere): a shard whose worker was killed stops through the ordinary interrupt
/// path (staging removed, exit 130) instead of running on as an orphan. If the parent is
/// already gone (we were reparented before asking), stop now.
pub fn stop_with_parent() {
    #[cfg(target_os = "linux")]
    // SAFETY: prctl(PR_SET_PDEATHSIG) and getppid(2) take no pointers.
    unsafe {
        let parent = libc::getppid();
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGTERM as libc::c_ulong,
            0,
            0,
            0,
        );
        if libc::getppid() != parent {
            request();
        }
    }
}

/// Ask the running work to stop (what the signal handler does; tests call it directly).
/// Async-signal-safe: atomics and kill(2) only.
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
    for slot in &CHILDREN {
        let pg = slot.load(Ordering::SeqCst);
        #[cfg(unix)]
        if pg != 0 {
            // SAFETY: kill(2) with a negative pid signals a process group; no memory is touched.
            unsafe {
                libc::kill(-(pg as i32), libc::SIGTERM);
            }
        }
        #[cfg(not(unix))]
        let _ = pg;
    }
}

/// Whether a stop was asked for.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// `Err(Error::Interrupted)` once a stop was asked for: called between units of work.
pub fn check() -> Result<()> {
    if requested() {
        Err(Error::Interrupted)
    } else {
        Ok(())
    }
}

/// A child process group registered for the interrupt; unregistered on drop.
#[derive(Debug)]
pub struct ChildGuard(u32);

/// Register a child's process group (its pid, for a child started with `process_group(0)`).
/// With every slot taken the child is still stopped by its runner, just not by the handler.
pub fn register_child(pgid: u32) -> ChildGuard {
    for slot in &CHILDREN {
        if slot
            .compare_exchange(0, pgid, Ordering::SeqCst, Ordering::SeqCst)
            .is_ok()
        {
            break;
        }
    }
    if requested() {
        // The stop came between spawning and registering.
        request();
    }
    ChildGuard(pgid)
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        for slot in &CHILDREN {
            let _ = slot.compare_exchange(self.0, 0, Ordering::SeqCst, Ordering::SeqCst);
        }
    }
}

/// Make the calling process's children die with it: `PR_SET_PDEATHSIG` on Linux, for a child
/// about to `exec` (used in `pre_exec`; `parent` is the spawning process's pid, taken before the
/// fork). A no-op elsewhere. The signal follows the spawning *thread*: spawn from a thread that
/// outlives the child (the main thread).
///
/// # Safety
/// Only async-signal-safe calls: meant for `CommandExt::pre_exec`.
#[cfg(unix)]
pub(crate) unsafe fn die_with_parent(parent: u32) -> std::io::Result<()> {
    #[cfg(target_os = "linux")]
    // SAFETY: prctl with PR_SET_PDEATHSIG takes a signal number; getppid has no arguments.
    unsafe {
        if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        // The parent may have died before prctl took effect: then we were re-parented.
        if libc::getppid() as u32 != parent {
            return Err(std::io::Error::other("the parent process is gone"));
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = parent;
    Ok(())
}
