//! Reading the files a scenario names, bounded: only regular files (a named pipe would hang the
//! reader, `/dev/zero` would fill its memory), and no larger than their kind can sensibly be.

use std::io::Read;
use std::path::Path;

use crate::ScenarioError;

/// The largest scenario file read, bytes: a scenario of a thousand buoys' positions is tens of
/// kilobytes.
pub const MAX_SCENARIO_BYTES: u64 = 4 << 20;
/// The largest site file read, bytes: a surveyed coastline of tens of thousands of points.
pub const MAX_SITE_BYTES: u64 = 32 << 20;

/// The text of `path`, if it is a regular file of at most `max_bytes`; the error names the file
/// and says what `what` it was to be.
pub fn read_text(path: &Path, what: &str, max_bytes: u64) -> Result<String, ScenarioError> {
    let fail = |message: String| ScenarioError { file: path.to_owned(), line: None, field: String::new(), message };
    // Before opening: opening a named pipe blocks until something writes to it.
    let meta = std::fs::metadata(path).map_err(|e| fail(format!("cannot read the {what}: {e}")))?;
    if !meta.is_file() {
        return Err(fail(format!("the {what} is not a regular file ({})", kind_of(&meta))));
    }
    if meta.len() > max_bytes {
        return Err(fail(format!("the {what} is {} bytes: at most {max_bytes} are read", meta.len())));
    }
    let file = std::fs::File::open(path).map_err(|e| fail(format!("cannot read the {what}: {e}")))?;
    let mut bytes = Vec::new();
    // Bounded again while reading: the file may have grown since it was looked at.
    file.take(max_bytes + 1).read_to_end(&mut bytes).map_err(|e| fail(format!("cannot read the {what}: {e}")))?;
    if bytes.len() as u64 > max_bytes {
        return Err(fail(format!("the {what} is over {max_bytes} bytes")));
    }
    String::from_utf8(bytes).map_err(|e| fail(format!("the {what} is not UTF-8 text (byte {})", e.utf8_error().valid_up_to())))
}

/// What a file that is not a regular one is: a directory, a named pipe, a device...
pub fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a named pipe"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a file"
    }
}
