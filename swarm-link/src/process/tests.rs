use super::*;

const SMAPS: &str = "\
00400000-00452000 r-xp 00000000 08:02 173521      /usr/bin/agent
Size:                328 kB
Rss:                 300 kB
Anonymous:             0 kB
VmFlags: rd ex mr mw me dw
00652000-00653000 r--p 00052000 08:02 173521      /usr/bin/agent
Size:                  4 kB
Rss:                   4 kB
Anonymous:             4 kB
00653000-00654000 rw-p 00053000 08:02 173521      /usr/bin/agent
Rss:                   4 kB
Anonymous:             0 kB
00e03000-00e24000 rw-p 00000000 00:00 0           [heap]
Rss:                 132 kB
Anonymous:           132 kB
7f1c00000000-7f1c00021000 r--p 00000000 08:02 5001 /usr/lib/locale/locale-archive
Rss:                  64 kB
Anonymous:             0 kB
7f1c10000000-7f1c10001000 r--s 00000000 00:1a 77  /dev/shm/iox2_segment
Rss:                   4 kB
Anonymous:             0 kB
7f1c20000000-7f1c20008000 r-xp 00000000 08:02 9001 /opt/old/lib.so (deleted)
Rss:                  32 kB
Anonymous:             0 kB
7f1c30000000-7f1c30002000 r-xp 00000000 00:00 0
Rss:                   8 kB
Anonymous:             0 kB
7ffd4a2b0000-7ffd4a2d1000 rw-p 00000000 00:00 0   [stack]
Rss:                  24 kB
Anonymous:            24 kB
";

#[test]
fn only_read_only_private_file_mappings_with_no_copied_page_may_be_dropped() {
    let found = crate::process::pristine_file_mappings(SMAPS);
    assert_eq!(
        found,
        vec![
            crate::process::FilePages { start: 0x400000, end: 0x452000, resident_bytes: 300 * 1024 },
            crate::process::FilePages { start: 0x7f1c00000000, end: 0x7f1c00021000, resident_bytes: 64 * 1024 },
        ],
        "code and a read-only file; not the relocated read-only data, the writable data, the heap, \
         a shared mapping, a deleted file, anonymous code or the stack"
    );
    // A block without its `Anonymous:` line cannot be shown pristine.
    assert_eq!(crate::process::pristine_file_mappings("00400000-00452000 r-xp 00000000 08:02 1 /bin/x\nRss: 8 kB\nAnonymous: x kB\n"), vec![]);
    for garbage in ["", "\n\n", "zz-yy r-xp 0 0 1 /x\nAnonymous: 0 kB", "Rss: 4 kB\nAnonymous: 0 kB\n", "00400000-00452000\n"] {
        assert_eq!(crate::process::pristine_file_mappings(garbage), vec![], "{garbage:?}");
    }
}

#[test]
fn only_the_stack_well_below_where_it_runs_is_given_back() {
    assert_eq!(memory::stack_of(SMAPS, 0x7ffd4a2c0010), Some((0x7ffd4a2b0000, 0x7ffd4a2d1000)));
    assert_eq!(memory::stack_of(SMAPS, 0x7ffd4a2d1000), None, "past its end");
    assert_eq!(memory::stack_of(SMAPS, 0x7ffd4a2affff), None, "below its start");
    assert_eq!(memory::stack_of(SMAPS, 0x00e03000), None, "the heap is not the stack");
    // Whole pages, `keep` bytes and the rest of the current page below `sp` kept.
    let page = 0x1000;
    assert_eq!(memory::stack_below(0x10000, 0x40123, 0x1000, page), Some((0x10000, 0x3f000)));
    assert_eq!(memory::stack_below(0x10000, 0x41000, 0x1000, page), Some((0x10000, 0x40000)));
    assert_eq!(memory::stack_below(0x10000, 0x11fff, 0x1000, page), None, "less than a page to give");
    assert_eq!(memory::stack_below(0x10000, 0x12000, 0x1000, page), Some((0x10000, 0x11000)));
    assert_eq!(memory::stack_below(0x10000, 0x10800, 0x10000, page), None, "sp within what is kept");
    assert_eq!(memory::stack_below(0, 0x800, 0x10000, page), None, "no underflow");
    // With 16 KiB pages (some ARM boards): the cut falls to a whole page.
    assert_eq!(memory::stack_below(0x10000, 0x47fff, 0x1000, 0x4000), Some((0x10000, 0x44000)));
}

#[test]
fn the_resident_set_is_read_in_bytes() {
    let rollup = std::fs::read_to_string("/proc/self/smaps_rollup").expect("smaps_rollup");
    let kib: u64 = rollup.lines().find_map(|l| l.strip_prefix("Rss:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok()).expect("Rss");
    let bytes = crate::process::resident_bytes();
    // Read moments apart: the same within a quarter.
    assert!(bytes * 4 > kib * 1024 * 3 && bytes * 3 < kib * 1024 * 4, "VmRSS {bytes} B, smaps_rollup {kib} KiB");
}

#[test]
fn a_process_has_exited_once_it_is_a_zombie_or_gone_not_while_it_runs() {
    assert_eq!(exit::state_of("42 (sleep) S 1 42 42 0"), Some('S'));
    // A command's name may hold spaces and parentheses: the state follows the last one.
    assert_eq!(exit::state_of("42 (a) b (c)) Z 1 42"), Some('Z'));
    assert_eq!(exit::state_of("no state"), None);
    let mut child = std::process::Command::new("/bin/sleep").arg("30").spawn().expect("sleep");
    /// Kills and reaps the child, even when an assertion fails.
    struct Reaped<'a>(&'a mut std::process::Child);
    impl Drop for Reaped<'_> {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let pid = child.id();
    let guard = Reaped(&mut child);
    assert!(!crate::process::has_exited(pid), "a sleeping process");
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), nix::sys::signal::Signal::SIGKILL).expect("kill");
    // Not reaped yet: a zombie, which holds no file any more.
    let zombie = |pid: u32| std::fs::read_to_string(format!("/proc/{pid}/stat")).ok().and_then(|s| exit::state_of(&s)) == Some('Z');
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !zombie(pid) {
        assert!(std::time::Instant::now() < deadline, "the child never became a zombie");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    assert!(crate::process::has_exited(pid), "a zombie");
    assert!(crate::process::is_exiting(pid), "a zombie");
    assert!(crate::process::wait_for_dead_parent(pid, std::time::Duration::ZERO), "a zombie has finished exiting");
    drop(guard);
    assert!(crate::process::has_exited(pid) && crate::process::is_exiting(pid), "a process reaped");
    // A process whose main thread runs is neither, even with other threads running: nothing
    // to wait for.
    let me = std::process::id();
    let other = std::thread::spawn(|| std::thread::sleep(std::time::Duration::from_millis(200)));
    assert!(!crate::process::is_exiting(me) && !crate::process::has_exited(me));
    assert!(crate::process::wait_for_dead_parent(me, std::time::Duration::ZERO));
    other.join().expect("thread");
}

#[test]
fn a_process_whose_main_thread_has_ended_is_waited_for_until_its_last_thread_ends() {
    use nix::unistd::{ForkResult, fork};
    // A child whose main thread ends while another runs on: what a parent killed outright
    // looks like to its children for a moment.
    // SAFETY: the child only starts a thread and ends threads; it never returns here.
    let child = match unsafe { fork() }.expect("fork") {
        ForkResult::Child => {
            std::thread::spawn(|| std::thread::sleep(std::time::Duration::from_millis(500)));
            // SAFETY: ends this thread only; the process ends with its last thread.
            unsafe { libc::syscall(libc::SYS_exit, 0) };
            unreachable!("the thread has ended");
        }
        ForkResult::Parent { child } => child,
    };
    /// Reaps the child, even when an assertion fails.
    struct Reaped(nix::unistd::Pid);
    impl Drop for Reaped {
        fn drop(&mut self) {
            let _ = nix::sys::signal::kill(self.0, nix::sys::signal::Signal::SIGKILL);
            let _ = nix::sys::wait::waitpid(self.0, None);
        }
    }
    let _reaped = Reaped(child);
    let pid = child.as_raw() as u32;
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !crate::process::is_exiting(pid) {
        assert!(std::time::Instant::now() < deadline, "the child's main thread never ended");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    assert!(!crate::process::has_exited(pid), "its other thread runs on");
    assert!(!crate::process::wait_for_dead_parent(pid, std::time::Duration::from_millis(50)), "not finished within 50 ms");
    assert!(crate::process::wait_for_dead_parent(pid, std::time::Duration::from_secs(60)), "finished once its last thread ended");
    assert!(crate::process::has_exited(pid));
}

#[test]
fn what_start_up_held_is_given_back_and_the_code_runs_on() {
    // The code this test binary has run so far, now dropped from its page tables, must come
    // back as it was: the same results from the same functions, computed again after.
    let digest = |n: u64| (0..n).fold(0xcbf2_9ce4_8422_2325u64, |h, i| (h ^ i).wrapping_mul(0x100_0000_01b3));
    let before = (digest(10_000), format!("{:?}", std::collections::BTreeMap::from([(1, "one"), (2, "two")])));
    let resident = crate::process::resident_bytes();
    assert!(resident > 0, "VmRSS read");
    let released = crate::process::release_start_up_pages();
    assert!(released > 0, "nothing given back of {resident} resident bytes");
    assert!(crate::process::resident_bytes() < resident, "the resident set did not fall");
    let after = (digest(10_000), format!("{:?}", std::collections::BTreeMap::from([(1, "one"), (2, "two")])));
    assert_eq!(before, after);
    // A second call finds (nearly) nothing more to give, and breaks nothing either.
    crate::process::release_start_up_pages();
    assert_eq!(digest(10_000), before.0);
}
