//! The bottom floor: what a run's processes live in, knowing nothing of scenarios or runs. Its
//! own directories ([`dir`]), private files ([`files`]), the locked output directory
//! ([`outdir`]), and the processes it starts and stops ([`launch`]).

pub mod dir;
pub mod files;
pub mod launch;
pub mod outdir;
