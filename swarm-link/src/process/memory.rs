//! What a process holds in memory, and giving back what start-up left it holding.

use crate::process::usage::resident_bytes;

/// A mapping of this process whose pages are the file's own (never written: code, read-only
/// data), from `/proc/self/smaps`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FilePages {
    pub start: usize,
    pub end: usize,
    pub resident_bytes: u64,
}

/// The mappings of `smaps` (the text of `/proc/<pid>/smaps`) that may be dropped from the
/// process and faulted in again from the file with the same bytes: private, not writable,
/// backed by a file, and none of their pages copied (`Anonymous: 0 kB`; a read-only segment
/// that the loader relocated, such as `.data.rel.ro`, has copies and is left alone).
pub fn pristine_file_mappings(smaps: &str) -> Vec<FilePages> {
    let mut found = Vec::new();
    let mut current: Option<(FilePages, bool)> = None;
    let finish = |m: Option<(FilePages, bool)>, found: &mut Vec<FilePages>| {
        if let Some((pages, true)) = m {
            found.push(pages);
        }
    };
    for line in smaps.lines() {
        let mut fields = line.split_whitespace();
        let Some(first) = fields.next() else { continue };
        if let Some((start, end)) = first.split_once('-').filter(|_| !first.ends_with(':')) {
            finish(current.take(), &mut found);
            let (Ok(start), Ok(end)) = (usize::from_str_radix(start, 16), usize::from_str_radix(end, 16)) else { continue };
            let perms = fields.next().unwrap_or("");
            let inode = fields.nth(2).unwrap_or("0");
            let path = fields.next().unwrap_or("");
            let candidate =
                perms.len() == 4 && perms.as_bytes()[0] == b'r' && perms.as_bytes()[1] == b'-' && perms.as_bytes()[3] == b'p' && inode != "0" && path.starts_with('/') && fields.next().is_none();
            current = Some((FilePages { start, end, resident_bytes: 0 }, candidate));
            continue;
        }
        let Some((pages, candidate)) = current.as_mut() else { continue };
        let kib = fields.next().and_then(|v| v.parse::<u64>().ok());
        match (first, kib) {
            ("Rss:", Some(kib)) => pages.resident_bytes = kib * 1024,
            ("Anonymous:", Some(kib)) if kib > 0 => *candidate = false,
            ("Anonymous:", None) => *candidate = false,
            _ => {}
        }
    }
    finish(current.take(), &mut found);
    found
}

/// Gives back what start-up left this process holding and the steady state does not use,
/// returning the resident bytes given back: the code and read-only data touched so far
/// (dropped from its page tables: the next touch maps a page again from the page cache, a
/// minor fault, so that what stays mapped is what the process goes on running; parsing a
/// zenoh configuration alone is over a megabyte of code), the free memory inside `malloc`'s
/// heaps, and the calling thread's stack below where it now is (to be called from the main
/// thread, at the top of its loop). The code's memory is the page cache's, shared by every
/// process of the binary: what changes there is what each one maps, its resident set.
pub fn release_start_up_pages() -> u64 {
    let Ok(smaps) = std::fs::read_to_string("/proc/self/smaps") else { return 0 };
    let rss_before = resident_bytes();
    for m in pristine_file_mappings(&smaps) {
        // SAFETY: the range is one whole private, read-only file mapping of this process
        // with no page of its own (checked above): dropping its pages loses nothing, the
        // next access reads the same bytes from the file. Nothing unmaps it meanwhile: the
        // loader's mappings stay for the process's life.
        let _ = unsafe { dont_need(m.start, m.end) };
    }
    return_free_heap();
    let here = 0u8;
    let sp = std::ptr::addr_of!(here) as usize;
    // 4 KiB on x86-64; 16 or 64 KiB on some ARM boards.
    // SAFETY: a query of a constant of the system.
    let page = usize::try_from(unsafe { libc::sysconf(libc::_SC_PAGESIZE) }).ok().filter(|p| p.is_power_of_two()).unwrap_or(4096);
    if let Some((start, cut)) = stack_of(&smaps, sp).and_then(|(start, _)| stack_below(start, sp, STACK_KEPT_BYTES, page)) {
        // SAFETY: anonymous stack pages below the live part of this thread's stack (nothing
        // of a thread lives below its stack pointer: x86-64 and AArch64 keep at most a
        // 128-byte red zone there, and a signal's handler runs after the call, not during
        // it): they read as zeros when next touched.
        let _ = unsafe { dont_need(start, cut) };
    }
    rss_before.saturating_sub(resident_bytes())
}

/// Returns the free memory inside `malloc`'s heaps to the kernel (glibc's `malloc_trim`; nothing
/// elsewhere), so that a long-running process's resident set is what it holds, not what its
/// threads' arenas once held.
pub fn return_free_heap() {
    // SAFETY: glibc's own call; it only returns free memory to the kernel.
    #[cfg(target_env = "gnu")]
    unsafe {
        libc::malloc_trim(0)
    };
}

/// What is kept of the stack below where [`release_start_up_pages`] runs, for the calls to come.
const STACK_KEPT_BYTES: usize = 64 * 1024;

/// The pages of a stack that starts (its lowest address) at `start` that lie more than `keep`
/// bytes below `sp`, whole pages of `page` bytes (a power of two): `[start, cut)`, if any.
pub(crate) fn stack_below(start: usize, sp: usize, keep: usize, page: usize) -> Option<(usize, usize)> {
    let cut = sp.saturating_sub(keep) & !(page - 1);
    (cut > start).then_some((start, cut))
}

/// `madvise(MADV_DONTNEED)` over `[start, end)`.
unsafe fn dont_need(start: usize, end: usize) -> nix::Result<()> {
    let Some(addr) = std::ptr::NonNull::new(start as *mut std::ffi::c_void) else { return Ok(()) };
    // SAFETY: the caller's.
    unsafe { nix::sys::mman::madvise(addr, end - start, nix::sys::mman::MmapAdvise::MADV_DONTNEED) }
}

/// The `[stack]` mapping of `smaps` if it holds `sp`: `(start, end)`.
pub(crate) fn stack_of(smaps: &str, sp: usize) -> Option<(usize, usize)> {
    smaps.lines().filter(|l| l.ends_with("[stack]")).find_map(|l| {
        let (start, end) = l.split_whitespace().next()?.split_once('-')?;
        let (start, end) = (usize::from_str_radix(start, 16).ok()?, usize::from_str_radix(end, 16).ok()?);
        (start..end).contains(&sp).then_some((start, end))
    })
}
