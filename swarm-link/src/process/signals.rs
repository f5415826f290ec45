//! The tick protocol's signals: which thread takes them, and a request to stop that is never
//! lost.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use nix::sys::signal::{SaFlags, SigAction, SigHandler, SigSet, Signal, sigaction};

/// Runs `start` (which starts threads: a zenoh session's runtime) on a short-lived thread that
/// blocks SIGTERM, SIGINT and SIGCONT, so that every thread it starts inherits the mask and
/// those signals always go to the caller, and waits for it. The process-wide signals of the
/// tick protocol (a request to stop, the SIGCONT that ends a pause) must interrupt the thread
/// that waits in [`crate::WakeListener::wait`]; the kernel gives a process's signal to
/// whichever thread does not block it, and a zenoh thread that took it would leave the wait to
/// run out its slice (a second a shut-down). The caller itself blocks nothing meanwhile: a
/// stop request while zenoh connects (which can take the run's whole start-up time) is taken
/// at once.
pub fn with_signals_for_this_thread<T: Send>(start: impl FnOnce() -> T + Send) -> T {
    use nix::sys::signal::{SigmaskHow, pthread_sigmask};
    std::thread::scope(|scope| {
        let starter = scope.spawn(|| {
            let mut set = SigSet::empty();
            for signal in [Signal::SIGTERM, Signal::SIGINT, Signal::SIGCONT] {
                set.add(signal);
            }
            // Fails only for an invalid argument; the threads would then merely take
            // signals as before.
            let _ = pthread_sigmask(SigmaskHow::SIG_BLOCK, Some(&set), None);
            start()
        });
        starter.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    })
}

/// Set for good once SIGTERM or SIGINT has come: a request to stop is never lost, whatever
/// comes after it (a SIGCONT that ends a pause overwrote iceoryx2's record of the last signal,
/// and a stopped process given SIGTERM then SIGCONT ran on).
static TERMINATED: AtomicBool = AtomicBool::new(false);

/// The handlers SIGTERM and SIGINT had before [`catch_termination`] (iceoryx2's, when a node
/// installed one), called after ours so that they still see the signal.
static PREVIOUS: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];

const CAUGHT: [Signal; 2] = [Signal::SIGTERM, Signal::SIGINT];

extern "C" fn on_termination(signal: libc::c_int) {
    TERMINATED.store(true, Ordering::SeqCst);
    if let Some(slot) = CAUGHT.iter().position(|s| *s as libc::c_int == signal) {
        let previous = PREVIOUS[slot].load(Ordering::SeqCst);
        if previous != libc::SIG_DFL && previous != libc::SIG_IGN && previous != on_termination as *const () as usize {
            // SAFETY: the address came from `sigaction` as this signal's handler, a plain
            // (`sa_handler`) one, which takes the signal's number.
            let handler: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(previous) };
            handler(signal);
        }
    }
}

/// Catches SIGTERM and SIGINT for [`termination_requested`], in front of whatever handler they
/// had (iceoryx2's, which a node installs: it is called after ours, with the same flags, so a
/// wait it interrupted is still interrupted). Call it after creating an iceoryx2 node, or at the
/// start of a process that has none; calling it again changes nothing.
pub fn catch_termination() -> nix::Result<()> {
    // iceoryx2 installs its handlers when its signal handler is first asked for, which may come
    // after this (its `termination_requested` asks): ask now, so that ours stays in front. What
    // it caught before is taken over.
    if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
        TERMINATED.store(true, Ordering::SeqCst);
    }
    for (slot, signal) in CAUGHT.iter().enumerate() {
        // SAFETY: only reads the current action (a null new action changes nothing).
        let current = unsafe { current_action(*signal) }?;
        if current.sa_sigaction == on_termination as *const () as usize {
            continue;
        }
        PREVIOUS[slot].store(if current.sa_flags & libc::SA_SIGINFO != 0 { libc::SIG_DFL } else { current.sa_sigaction }, Ordering::SeqCst);
        let flags = SaFlags::from_bits_truncate(current.sa_flags) - SaFlags::SA_SIGINFO - SaFlags::SA_RESETHAND;
        let action = SigAction::new(SigHandler::Handler(on_termination), flags, SigSet::empty());
        // SAFETY: the handler stores to an atomic and calls the handler the signal had, both
        // async-signal-safe as that handler was.
        unsafe { sigaction(*signal, &action) }?;
    }
    Ok(())
}

/// The action `signal` has now, as the C library gives it.
unsafe fn current_action(signal: Signal) -> nix::Result<libc::sigaction> {
    let mut old = std::mem::MaybeUninit::<libc::sigaction>::zeroed();
    // SAFETY: a null new action only reads the old one into `old`.
    let rc = unsafe { libc::sigaction(signal as libc::c_int, std::ptr::null(), old.as_mut_ptr()) };
    nix::errno::Errno::result(rc)?;
    // SAFETY: `sigaction` filled it (and it was zeroed before).
    Ok(unsafe { old.assume_init() })
}

/// Whether SIGTERM or SIGINT has come since [`catch_termination`]: once true, true for good.
pub fn termination_requested() -> bool {
    TERMINATED.load(Ordering::SeqCst)
}
