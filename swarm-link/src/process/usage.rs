//! What a process uses: its resident set, its CPU time.

/// The resident set of process `pid` (`VmRSS`), KiB, if it could be read.
pub fn resident_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status.lines().find_map(|l| l.strip_prefix("VmRSS:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// This process's resident set, bytes, 0 if unknown.
pub fn resident_bytes() -> u64 {
    resident_kib(std::process::id()).map_or(0, |k| k * 1024)
}

/// CPU time this process has used so far, all threads, ns: what the run's figures of where
/// a tick's time goes are made of (wall time on a busy machine includes waiting for a core).
pub fn cpu_ns() -> u64 {
    use nix::time::{ClockId, clock_gettime};
    clock_gettime(ClockId::CLOCK_PROCESS_CPUTIME_ID).map(|t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64).unwrap_or(0)
}
