//! What every testbed binary does first: its logging, and reading its configuration.

use std::path::Path;

/// What every testbed binary does first: log to stderr (its log file) with `filter`, or
/// `BST_LOG`, or `info` (raising its open-file limit on the way).
pub fn init_logging(filter: Option<&str>) {
    crate::process::limits::raise_fd_limit();
    let filter = match filter {
        Some(f) => tracing_subscriber::EnvFilter::new(f),
        None => tracing_subscriber::EnvFilter::try_from_env("BST_LOG").unwrap_or_else(|_| "info".into()),
    };
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(false).init();
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}:{line}: {message}")]
    Parse { path: String, line: usize, message: String },
}

/// Reads a binary's TOML configuration, naming the file (and the line) in any error.
pub fn read_config<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: name.clone(), source })?;
    toml::from_str(&text).map_err(|e| ConfigError::Parse { path: name, line: e.span().map(|s| text[..s.start].matches('\n').count() + 1).unwrap_or(0), message: e.message().trim().to_owned() })
}
