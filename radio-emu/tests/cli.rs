//! The radio-emu binary's command line: a configuration it cannot use is a clear error naming the file.

use std::process::Command;

#[test]
fn missing_config_names_the_file() {
    let out = Command::new(env!("CARGO_BIN_EXE_radio-emu")).arg("/nonexistent/radio-emu.toml").output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/radio-emu.toml"), "{err}");
}

#[test]
fn malformed_config_names_the_file() {
    let dir = std::env::temp_dir().join(format!("radio-emu-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(&path, "seed = \"one\"\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_radio-emu")).arg(&path).output().unwrap();
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml"), "{err}");
}
