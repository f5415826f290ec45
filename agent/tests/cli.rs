//! The agent binary's own command line: a bad configuration is a clear error naming the file.

use std::process::Command;

fn agent() -> Command {
    Command::new(env!("CARGO_BIN_EXE_agent"))
}

#[test]
fn missing_config_names_the_file() {
    let out = agent().arg("/nonexistent/buoy-7.toml").output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/buoy-7.toml") && err.contains("cannot read"), "{err}");
}

#[test]
fn unknown_key_names_file_and_line() {
    let dir = std::env::temp_dir().join(format!("agent-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("buoy.toml");
    std::fs::write(&path, "id = 3\nclass = \"v1\"\nmax_speed = 0.5\n").unwrap();
    let out = agent().arg(&path).output().unwrap();
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("buoy.toml:3") && err.contains("max_speed"), "{err}");
}
