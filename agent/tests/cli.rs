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

/// A stop request while the buoy's radio is still trying to reach its router (which may take the
/// run's whole start-up time) stops it at once: zenoh's threads must not hold the signal back.
/// The agent is told to keep trying for ten minutes; taken at once, SIGTERM ends it by its
/// default action. A watchdog kills it after a minute, which the assertion then reports.
#[test]
fn a_stop_request_while_the_radio_connects_stops_the_agent() {
    use std::io::{BufRead, BufReader};
    use std::os::unix::process::ExitStatusExt;
    use std::time::{Duration, Instant};

    let dir = std::env::temp_dir().join(format!("agent-cli-stop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let nowhere = dir.join("no-router.sock");
    std::fs::write(
        dir.join("zenoh.json5"),
        format!(
            r#"{{ mode: "client", connect: {{ endpoints: ["unixsock-stream/{}"], timeout_ms: 600000, exit_on_failure: true }},
               scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }} }}"#,
            nowhere.display()
        ),
    )
    .unwrap();
    let config = dir.join("buoy.toml");
    std::fs::write(
        &config,
        format!(
            r#"id = 0
class = "v1"
max_speed_mps = 0.5
control_hz = 10.0
beacon_hz = 1.0
neighbour_expiry_s = 5.0
zenoh_config = "zenoh.json5"

[hull]
effective_mass_kg = 11.1
max_thrust_n = 3.66
drag_linear_n_s_per_m = 1.0
drag_quadratic_n_s2_per_m2 = 15.6
thrust_curve_exponent = 2.0

[security]
swarm_key = "acf234d1d9f53c437d96576938cc35479ae61bfd62b4d1c4b4b71e01dee6fd9c"
mission_public_key = "81be3d9843bb8baace9d6f9d2cfe4a8651bc69852e461fee4f89a820fce54fee"

[hardware]
backend = "iceoryx2"
node = "b0"

[hardware.ipc]
prefix = "iox2_agent-cli-stop-{pid}_"
run_id = "agent-cli-stop-{pid}"
root_dir = "{root}"
max_nodes = 1
"#,
            pid = std::process::id(),
            root = dir.join("iceoryx2").display()
        ),
    )
    .unwrap();
    let mut child = agent().arg(&config).stderr(std::process::Stdio::piped()).spawn().unwrap();
    // Once it says it cannot reach the router, it is inside zenoh's connect loop.
    let stderr = child.stderr.take().unwrap();
    let (said, hear) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if line.contains("no-router.sock") {
                let _ = said.send(());
            }
        }
    });
    let connecting = hear.recv_timeout(Duration::from_secs(60)).is_ok();
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(child.id() as i32), nix::sys::signal::Signal::SIGTERM).unwrap();
    let watchdog = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > watchdog {
            child.kill().unwrap();
            break child.wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    std::fs::remove_dir_all(&dir).ok();
    assert!(connecting, "the agent never said it was trying to reach the router");
    let sigterm = nix::sys::signal::Signal::SIGTERM as i32;
    assert_eq!(status.signal(), Some(sigterm), "{status:?}: not ended by the SIGTERM (a watchdog's SIGKILL is 9)");
}
