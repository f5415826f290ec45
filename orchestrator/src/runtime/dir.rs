//! A run's own directories outside its output directory: one for its unix sockets in the temp
//! directory, one of the same name on tmpfs for its iceoryx2 files; and the clean-up of those
//! that runs killed with SIGKILL left behind.

use std::path::{Path, PathBuf};

use swarm_link::{Ipc, IpcSettings};

use crate::runtime::files::private_dir;

/// Where iceoryx2 keeps a run's service descriptions: tmpfs. iceoryx2 syncs each description to
/// its file system as it creates it; on a disk that is a flush per service, three per buoy, and
/// a thousand buoys' world spent 47 s creating them.
fn ipc_parent_dir() -> PathBuf {
    let shm = Path::new("/dev/shm");
    if shm.is_dir() { shm.to_owned() } else { std::env::temp_dir() }
}

/// Removes what orchestrators and host daemons that died without cleaning up (killed with
/// SIGKILL) left: their runtime directories, and their runs' shared memory, found by the run's
/// name. Before a directory goes, the iceoryx2 resources of the dead nodes it describes are
/// removed through iceoryx2 itself; then whatever of the run is left in `/dev/shm`.
pub fn remove_stale_runtime_dirs() {
    for parent in [std::env::temp_dir(), ipc_parent_dir()] {
        let Ok(entries) = std::fs::read_dir(parent) else { continue };
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(pid) = name.strip_prefix("bst-").and_then(|rest| rest.split('-').next()).and_then(|p| p.parse::<u32>().ok()) else {
                continue;
            };
            if !Path::new(&format!("/proc/{pid}")).exists() {
                let settings = IpcSettings::for_run(&name, entry.path().join("iceoryx2"), 1);
                if settings.root_dir.join("nodes").is_dir()
                    && let Ok(janitor) = Ipc::new_cleaning_up(&settings, "janitor")
                {
                    janitor.cleanup_dead_nodes();
                }
                let _ = std::fs::remove_dir_all(entry.path());
                settings.remove_run_files();
            }
        }
    }
}

/// A unique, short directory for the run's sockets (a unix socket path must stay under 108
/// bytes, whatever `--out` is), and one of the same name on tmpfs for its iceoryx2 files, both
/// private to the user and removed when dropped: whatever happens, nothing of the run's own files
/// outlives it.
pub struct RuntimeDir {
    pub sockets: PathBuf,
    pub ipc_root: PathBuf,
}

impl RuntimeDir {
    pub fn create() -> anyhow::Result<Self> {
        remove_stale_runtime_dirs();
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH)?.subsec_nanos();
        let name = format!("bst-{}-{nanos:x}", std::process::id());
        let dir = Self { sockets: std::env::temp_dir().join(&name), ipc_root: ipc_parent_dir().join(&name).join("iceoryx2") };
        private_dir(&dir.sockets)?;
        private_dir(dir.ipc_root.parent().expect("a parent"))?;
        private_dir(&dir.ipc_root)?;
        Ok(dir)
    }

    /// The run's name: the directories' own, and its iceoryx2 files' ([`swarm_link::run_prefix`]).
    pub fn name(&self) -> &str {
        self.sockets.file_name().and_then(|f| f.to_str()).unwrap_or("bst-run")
    }

    /// The run's iceoryx2 settings, for a run of `max_nodes` radio nodes.
    pub fn ipc_settings(&self, max_nodes: usize) -> IpcSettings {
        IpcSettings::for_run(self.name(), self.ipc_root.clone(), max_nodes)
    }
}

impl Drop for RuntimeDir {
    /// After the run's last process: its directories, and what is left of its shared memory
    /// (iceoryx2's node counter for its prefix, and anything a killed process left).
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.sockets);
        if let Some(parent) = self.ipc_root.parent() {
            let _ = std::fs::remove_dir_all(parent);
        }
        self.ipc_settings(1).remove_run_files();
    }
}
