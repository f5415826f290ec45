//! Runs over several hosts on this machine, and the bridge's round trip.

use std::time::{Duration, Instant};

use crate::run::{range_for_neighbours, run_scenario_text};
use crate::{RemovedOnDrop, middle};

/// One run over `hosts` hosts (the orchestrator's own and `hosts - 1` host daemons on this
/// machine, over TCP on loopback), medians over repeats.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HostsBench {
    pub hosts: usize,
    pub buoys: usize,
    pub wall_per_tick_ms: f64,
    pub cpu_ms_per_tick: f64,
    pub orchestrator_cpu_ms_per_tick: f64,
    pub world_cpu_ms_per_tick: f64,
    pub radio_cpu_ms_per_tick: f64,
}

/// The bench scenario at `buoys`, split evenly over 1, 2, 3, ... hosts: the host daemons run on
/// this machine, each with its own iceoryx2 directory and run id, joined over TCP on loopback.
/// On one machine the hosts share its two cores: what this measures is what the bridges and the
/// round trips add to a tick, not what more machines would gain.
pub fn hosts(buoys: usize, host_counts: &[usize], duration_s: f64, repeats: usize) -> anyhow::Result<Vec<HostsBench>> {
    let mut out = Vec::new();
    let base = 30_000 + (std::process::id() % 1000) as u16 * 20;
    let mut port = base;
    for &h in host_counts {
        anyhow::ensure!(h >= 1, "a run has at least one host");
        let mut runs = Vec::new();
        for k in 0..repeats {
            port += 2;
            let dir = std::env::temp_dir().join(format!("bst-bench-hosts-{}-{h}-{k}", std::process::id()));
            let _removed = RemovedOnDrop(dir.clone());
            std::fs::create_dir_all(&dir)?;
            let names: Vec<String> = (1..h).map(|i| format!("h{i}")).collect();
            let mut text = run_scenario_text(buoys, duration_s, 1.0, false, Some(range_for_neighbours(25.0)));
            let key_file = dir.join("hosts.key");
            orchestrator::runtime::files::write_private(&key_file, "bench-key-0123456789\n")?;
            if h > 1 {
                let quoted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
                text += &format!("\n[hosts]\nremote = [{}]\nlisten = \"tcp/127.0.0.1:{port}\"\nkey_file = \"hosts.key\"\n", quoted.join(", "));
            }
            let path = dir.join("bench.toml");
            std::fs::write(&path, text)?;
            let mut daemons = orchestrator::runtime::launch::Children::default();
            let orchestrator = orchestrator::runtime::launch::binary("orchestrator")?;
            for name in &names {
                let join = format!("tcp/127.0.0.1:{port}");
                let host_out = dir.join(format!("host-{name}"));
                let words = ["host", "--join", &join, "--name", name, "--once", "--key-file"];
                let args: Vec<&std::ffi::OsStr> = words.iter().map(std::ffi::OsStr::new).chain([key_file.as_os_str(), std::ffi::OsStr::new("--out"), host_out.as_os_str()]).collect();
                daemons.spawn(name, &orchestrator, &args, &dir.join(format!("host-{name}.log")))?;
            }
            let loaded = swarm_scenario::load(&path)?;
            let opts = orchestrator::plan::options::RunOptions { out: dir.join("out"), ..Default::default() };
            let summary = orchestrator::run::run(&loaded, &opts)?;
            daemons.stop_all(Duration::from_secs(15));
            anyhow::ensure!(summary.outcome == "completed", "hosts bench with {h} hosts: {}", summary.outcome);
            anyhow::ensure!(summary.agents_failed == 0, "hosts bench with {h} hosts: {} agents failed", summary.agents_failed);
            let ticks = summary.ticks_recorded as f64;
            runs.push(HostsBench {
                hosts: h,
                buoys,
                wall_per_tick_ms: summary.tick_loop_wall_s * 1e3 / (ticks - 1.0),
                cpu_ms_per_tick: summary.cpu_ms_per_tick.total,
                orchestrator_cpu_ms_per_tick: summary.cpu_ms_per_tick.orchestrator,
                world_cpu_ms_per_tick: summary.cpu_ms_per_tick.world,
                radio_cpu_ms_per_tick: summary.cpu_ms_per_tick.radio_emulator,
            });
        }
        runs.sort_by(|a, b| a.wall_per_tick_ms.total_cmp(&b.wall_per_tick_ms));
        out.push(runs.swap_remove(runs.len() / 2));
    }
    Ok(out)
}

/// One bridge round trip over zenoh: the orchestrator's router puts a tick's `HostSensors` for
/// `buoys` buoys (each frame with 25 deliveries named) to a host's client session over TCP on
/// loopback, which hands it to a thread that puts it back. Median over `rounds`, µs, and the
/// batch's size, bytes.
pub fn host_round_trip(buoys: usize, rounds: usize) -> anyhow::Result<(usize, f64)> {
    use zenoh::Wait;
    let port = 29_000 + (std::process::id() % 1000) as u16;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let open = |json: String| -> anyhow::Result<zenoh::Session> {
        let config = zenoh::Config::from_json5(&json).map_err(|e| anyhow::anyhow!("zenoh configuration: {e}"))?;
        zenoh::open(config).wait().map_err(|e| anyhow::anyhow!("zenoh: {e}"))
    };
    // The real configuration: the host logged in, under the router's access control.
    let dir = std::env::temp_dir().join(format!("bst-bench-rtt-{}", std::process::id()));
    let _removed = RemovedOnDrop(dir.clone());
    std::fs::create_dir_all(&dir)?;
    let credentials = dir.join("credentials.txt");
    let key = "bench-key-0123456789";
    orchestrator::runtime::files::write_private(&credentials, &format!("h1:{key}\n"))?;
    let router = open(swarm_link::host_config::orchestrator(&endpoint, &credentials.display().to_string(), &["h1".to_owned()]))?;
    let client = open(swarm_link::host_config::host(&endpoint, "h1", key))?;
    let (ping_key, pong_key) = (swarm_link::host_keys::sensors("h1"), swarm_link::host_keys::answers("h1"));
    let (ping_tx, ping_rx) = std::sync::mpsc::channel::<Vec<u8>>();
    let _ping = client
        .declare_subscriber(ping_key.clone())
        .callback(move |s| {
            let _ = ping_tx.send(s.payload().to_bytes().into_owned());
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    let echo = {
        let client = client.clone();
        std::thread::spawn(move || {
            while let Ok(bytes) = ping_rx.recv() {
                if bytes.is_empty() || client.put(pong_key.clone(), bytes).express(true).wait().is_err() {
                    break;
                }
            }
        })
    };
    let (pong_tx, pong_rx) = std::sync::mpsc::channel::<Vec<u8>>();
    let _pong = router
        .declare_subscriber(swarm_link::host_keys::answers("h1"))
        .callback(move |s| {
            let _ = pong_tx.send(s.payload().to_bytes().into_owned());
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    let frame = swarm_core::wire::SensorFrame {
        tick: 1,
        t_ns: 100_000_000,
        gps: Some(swarm_core::wire::GpsFix { position: swarm_core::LatLon { lat_deg: 1.3, lon_deg: 103.9 }, quality: swarm_core::wire::FixQuality::Fix3D, t_ns: 1, velocity_mps: [0.1, 0.2] }),
        heading_rad: Some(1.0),
        battery_fraction: 0.9,
        // Digests are eight random-looking bytes: postcard spends ten on each.
        radio_delivered: (1..=25u64).map(|i| i.wrapping_mul(0x9E37_79B9_7F4A_7C15)).collect(),
    };
    let batch = swarm_core::wire::encode(&swarm_core::wire::HostSensors { tick: 1, frames: (0..buoys as u32).map(|i| (i, frame.clone())).collect() });
    // Until the routes are in place: the first pongs.
    let mut times = Vec::with_capacity(rounds);
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        router.put(ping_key.clone(), batch.clone()).express(true).wait().map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        if pong_rx.recv_timeout(Duration::from_millis(100)).is_ok() {
            break;
        }
    }
    while pong_rx.try_recv().is_ok() {}
    for _ in 0..rounds {
        let start = Instant::now();
        router.put(ping_key.clone(), batch.clone()).express(true).wait().map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        pong_rx.recv_timeout(Duration::from_secs(5)).map_err(|_| anyhow::anyhow!("no pong within 5 s"))?;
        times.push(start.elapsed().as_secs_f64() * 1e6);
    }
    let _ = router.put(ping_key, Vec::<u8>::new()).wait();
    drop(_ping);
    let _ = echo.join();
    Ok((batch.len(), middle(times)))
}
