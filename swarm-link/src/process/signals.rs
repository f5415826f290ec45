//! Which thread takes the tick protocol's signals.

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
    use nix::sys::signal::{SigSet, SigmaskHow, Signal, pthread_sigmask};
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
