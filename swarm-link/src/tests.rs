use std::time::Duration;

use super::*;

/// Removes a test's iceoryx2 directory and its run's files in /dev/shm, even when an assertion
/// fails.
struct RemovedDir(std::path::PathBuf, IpcSettings);
impl Drop for RemovedDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
        self.1.remove_run_files();
    }
}

/// A test's own iceoryx2 run, `tag` naming it among the tests, in a directory of its own
/// that goes with the guard.
fn test_ipc(tag: &str) -> (IpcSettings, RemovedDir) {
    let run = format!("bst-link-{tag}-{}", std::process::id());
    let root = std::env::temp_dir().join(&run);
    let settings = IpcSettings::for_run(&run, root.clone(), 4);
    (settings.clone(), RemovedDir(root, settings))
}

/// Notifies `id` on the world's wake-up event from another node (another process's, here a
/// thread's), 50 ms after the call: while the caller's wait blocks, whatever it waits with.
fn notify_from_another_node<'scope>(s: &'scope std::thread::Scope<'scope, '_>, settings: &'scope IpcSettings, id: EventId) {
    s.spawn(move || {
        let other = Ipc::new(settings, "notifier").expect("node");
        let notifier = other.notifier(names::WORLD_WAKE).expect("notifier");
        std::thread::sleep(Duration::from_millis(50));
        notifier.notify_id(id).expect("notify");
    });
}

#[test]
fn a_wait_returns_what_was_notified_and_nothing_once_its_time_is_up() {
    let (settings, _removed) = test_ipc("test");
    {
        let ipc = Ipc::new(&settings, "waiter").expect("node");
        let listener = ipc.listener(names::WORLD_WAKE).expect("listener");
        let notifier = ipc.notifier(names::WORLD_WAKE).expect("notifier");
        assert_eq!(listener.wait(&ipc, Duration::from_millis(20)).expect("wait"), Vec::<EventId>::new());
        notifier.notify_id(EventId::new(3)).expect("notify");
        assert_eq!(listener.wait(&ipc, Duration::from_secs(60)).expect("wait"), vec![EventId::new(3)]);
        // Several notifications before the wait: every id, at once; then none is left over.
        notifier.notify_id(EventId::new(1)).expect("notify");
        notifier.notify_id(EventId::new(2)).expect("notify");
        let mut ids = listener.wait(&ipc, Duration::from_secs(60)).expect("wait");
        ids.sort_by_key(|id| id.as_value());
        assert_eq!(ids, vec![EventId::new(1), EventId::new(2)]);
        assert_eq!(listener.drain().expect("drain"), Vec::<EventId>::new());
        // From another process's node (here a thread's), while the wait blocks.
        let late = std::thread::scope(|s| {
            notify_from_another_node(s, &settings, EventId::new(2));
            listener.wait(&ipc, Duration::from_secs(60)).expect("wait")
        });
        assert_eq!(late, vec![EventId::new(2)]);
    }
}

/// The futex trigger (`futex`) under the protocol's own pattern, a wake-up answered by a
/// wake-up, thousands of times between two nodes (each its own mapping of the events' shared
/// memory, as two processes have): a wake-up lost anywhere leaves one side waiting, and its
/// wait comes back empty (the bound only keeps a failure from hanging the suite).
#[test]
fn no_wake_up_is_lost_in_thousands_of_wake_ups_answered_by_wake_ups() {
    let (settings, _removed) = test_ipc("pingpong");
    const ROUNDS: usize = 5_000;
    let bound = Duration::from_secs(20);
    let a = Ipc::new(&settings, "a").expect("node");
    let to_a = a.listener("ping/a").expect("listener");
    let answered = std::thread::scope(|s| {
        let (ready, b_is_ready) = std::sync::mpsc::channel();
        let settings = &settings;
        let b_side = s.spawn(move || {
            let b = Ipc::new(settings, "b").expect("node");
            let to_b = b.listener("ping/b").expect("listener");
            let b_to_a = b.notifier("ping/a").expect("notifier");
            ready.send(()).expect("ready");
            for round in 0..ROUNDS {
                let ids = to_b.wait(&b, bound).expect("wait");
                assert_eq!(ids, vec![EventId::new(round % 3)], "round {round}: b's wake-up");
                b_to_a.notify_id(EventId::new((round + 1) % 3)).expect("notify");
            }
        });
        b_is_ready.recv().expect("b ready");
        let a_to_b = a.notifier("ping/b").expect("notifier");
        let mut answered = 0;
        for round in 0..ROUNDS {
            a_to_b.notify_id(EventId::new(round % 3)).expect("notify");
            if to_a.wait(&a, bound).expect("wait") != vec![EventId::new((round + 1) % 3)] {
                break;
            }
            answered += 1;
        }
        b_side.join().expect("b");
        answered
    });
    assert_eq!(answered, ROUNDS, "a wake-up was lost after {answered} rounds");
}

/// "Blocking, never polling": a wait that nothing wakes sleeps, so its thread takes next to
/// no CPU for it however long it lasts (a trigger that looked again and again would take a
/// good part of the wait's time in CPU, even on a machine loaded enough to give it a tenth).
/// And iceoryx2's untimed wait on the same trigger returns what a later notify sent.
#[test]
fn a_wait_that_nothing_wakes_sleeps_and_an_untimed_wait_is_woken() {
    fn thread_cpu() -> Duration {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: a valid timespec for the call.
        assert_eq!(unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) }, 0);
        Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
    }
    let (settings, _removed) = test_ipc("sleep");
    let ipc = Ipc::new(&settings, "sleeper").expect("node");
    let listener = ipc.listener(names::WORLD_WAKE).expect("listener");
    let notifier = ipc.notifier(names::WORLD_WAKE).expect("notifier");
    // Woken once and drained, so that the trigger has a past to compare with.
    notifier.notify_id(EventId::new(1)).expect("notify");
    assert_eq!(listener.wait(&ipc, Duration::from_secs(60)).expect("wait"), vec![EventId::new(1)]);
    let before = thread_cpu();
    assert_eq!(listener.wait(&ipc, Duration::from_millis(500)).expect("wait"), Vec::<EventId>::new());
    let spent = thread_cpu() - before;
    assert!(spent < Duration::from_millis(25), "a 500 ms wait with nothing to wake it took {spent:?} of CPU");
    let woken = std::thread::scope(|s| {
        notify_from_another_node(s, &settings, EventId::new(2));
        let mut ids = Vec::new();
        listener.listener.blocking_wait(|e| ids.push(e.id)).expect("blocking wait");
        ids
    });
    assert_eq!(woken, vec![EventId::new(2)]);
}

#[test]
fn threads_started_for_zenoh_leave_the_protocols_signals_to_the_caller() {
    use nix::sys::signal::{SigSet, SigmaskHow, Signal, pthread_sigmask};
    fn blocked() -> SigSet {
        let mut mask = SigSet::empty();
        pthread_sigmask(SigmaskHow::SIG_BLOCK, None, Some(&mut mask)).expect("mask");
        mask
    }
    let caller = std::thread::current().id();
    let (started, on_the_caller) = process::with_signals_for_this_thread(|| (std::thread::spawn(blocked).join().expect("thread"), std::thread::current().id() == caller));
    let after = blocked();
    // Not on the caller's thread: the caller can take a stop request while zenoh connects.
    assert!(!on_the_caller, "started on the caller's thread");
    for signal in [Signal::SIGTERM, Signal::SIGINT, Signal::SIGCONT] {
        assert!(started.contains(signal), "{signal:?} not blocked in a thread started inside");
        assert!(!after.contains(signal), "{signal:?} blocked in the caller");
    }
}

#[test]
fn a_node_frame_up_to_its_limit_arrives_whole_and_a_larger_one_is_refused_by_name() {
    let (settings, _removed) = test_ipc("frame");
    let ipc = Ipc::new(&settings, "framer").expect("node");
    let service = names::sensors("b7");
    let tx = ipc.publisher(&service).expect("publisher");
    let rx = ipc.subscriber(&service).expect("subscriber");
    for len in [0, 1, 4096, 4097, NODE_FRAME_MAX_BYTES] {
        let frame: Vec<u8> = (0..len).map(|i| (i * 7 + len) as u8).collect();
        tx.send_bytes(&frame).expect("send");
        assert_eq!(rx.try_recv_bytes().expect("receive").as_deref(), Some(&frame[..]), "a frame of {len} bytes");
    }
    match tx.send_bytes(&vec![0; NODE_FRAME_MAX_BYTES + 1]) {
        Err(LinkError::FrameTooLarge { service: named, bytes, max_bytes }) => {
            assert_eq!((named.as_str(), bytes, max_bytes), (service.as_str(), NODE_FRAME_MAX_BYTES + 1, NODE_FRAME_MAX_BYTES));
        }
        other => panic!("a frame over the limit: {other:?}"),
    }
    assert_eq!(rx.try_recv_bytes().expect("receive"), None, "nothing of the refused frame arrives");
    // A shared service's frames (a tick's whole radio frame) grow as they must.
    let shared = ipc.publisher(names::RADIO_FRAMES).expect("publisher");
    let shared_rx = ipc.subscriber(names::RADIO_FRAMES).expect("subscriber");
    let big = vec![5u8; 3 * NODE_FRAME_MAX_BYTES];
    shared.send_bytes(&big).expect("send");
    assert_eq!(shared_rx.try_recv_bytes().expect("receive"), Some(big));
}
