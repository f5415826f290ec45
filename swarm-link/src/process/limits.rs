//! The limits a process runs under: open files.

/// Raises this process's limit of open files as far as it may: to the kernel's ceiling
/// (`fs.nr_open`) where the process is allowed to raise its hard limit (root), else its soft
/// limit to its hard one. The world holds a couple of dozen iceoryx2 descriptors per buoy,
/// more than the usual soft limit of 1,024 (and a hard limit of 20,000) allows for a thousand
/// buoys. Children inherit the raised limits.
pub fn raise_fd_limit() {
    use nix::sys::resource::{Resource, getrlimit, setrlimit};
    let ceiling = std::fs::read_to_string("/proc/sys/fs/nr_open").ok().and_then(|t| t.trim().parse::<u64>().ok());
    if let Ok((soft, hard)) = getrlimit(Resource::RLIMIT_NOFILE) {
        let raised = ceiling.filter(|c| *c > hard).is_some_and(|c| setrlimit(Resource::RLIMIT_NOFILE, c, c).is_ok());
        if !raised && soft < hard {
            let _ = setrlimit(Resource::RLIMIT_NOFILE, hard, hard);
        }
    }
}
