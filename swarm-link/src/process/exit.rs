//! Whether a process has ended, and waiting for a dying parent to finish.

use std::path::Path;

/// Whether process `pid` has finished exiting: each of its threads gone or a zombie (a
/// thread releases its files, and with the last of them the process's file locks, before it
/// becomes one). True for a process that does not exist.
pub fn has_exited(pid: u32) -> bool {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { return true };
    tasks.flatten().all(|task| ended(&task.path().join("stat")))
}

/// Whether the task of a `/proc/.../stat` file has ended: a zombie, dead, or gone.
fn ended(stat: &Path) -> bool {
    std::fs::read_to_string(stat).map_or(true, |stat| matches!(state_of(&stat), Some('Z' | 'X')))
}

/// The state letter of a `/proc/.../stat` line (after the command's name, which may hold
/// spaces and parentheses).
pub(crate) fn state_of(stat: &str) -> Option<char> {
    stat.rsplit_once(')').and_then(|(_, rest)| rest.trim_start().chars().next())
}

/// Whether process `pid` is dying or gone: its main thread has ended (a zombie, kept as the
/// process's leader until its last thread ends) or the process no longer exists.
pub fn is_exiting(pid: u32) -> bool {
    ended(Path::new(&format!("/proc/{pid}/stat")))
}

/// For a process whose parent (`parent`, read at its start) may die before it: if the parent
/// is dying, waits up to `timeout` until it has finished exiting; returns whether it has (or
/// was not dying). A parent killed outright sends its children their death signal
/// (`PR_SET_PDEATHSIG`) as its main thread ends, while its other threads may still hold its
/// files and the locks that tell iceoryx2 its nodes are alive: what a child then cleans up of
/// the dead must wait for them, or the parent's nodes are left behind as alive. (The parent's
/// pid does not tell: the kernel first hands the child to another of the parent's threads.)
pub fn wait_for_dead_parent(parent: u32, timeout: std::time::Duration) -> bool {
    if !is_exiting(parent) {
        return true;
    }
    let deadline = std::time::Instant::now() + timeout;
    while !has_exited(parent) {
        if std::time::Instant::now() >= deadline {
            return false;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    true
}
