//! The tick protocol's wake-ups: the lockstep floor at a size, and one wake-up answered by another.

use std::time::{Duration, Instant};

use crate::middle;

/// The lockstep protocol's floor: wall time per tick for the world's side of the tick (a sensor
/// frame and a wake-up to each of `n` processes, and their answers) when those processes do
/// nothing else: the agent's own hardware link ([`agent::hal::Emulated`]) answering every cycle
/// with no radio, no control law, no recorder and no world models. Median of `repeats` runs of
/// `ticks` ticks, ms.
pub fn wake_floor(n: usize, ticks: u64, repeats: usize) -> anyhow::Result<f64> {
    use swarm_core::wire::{ActuatorFrame, READY_TICK, SensorFrame};
    use swarm_link::{Ipc, IpcSettings, names};
    let dir = std::env::temp_dir().join(format!("bst-floor-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let settings = IpcSettings::for_run(&format!("bst-floor-{}-{n}", std::process::id()), dir.join("iceoryx2"), n + 1);
    let settings_path = dir.join("ipc.toml");
    std::fs::write(&settings_path, toml::to_string(&settings)?)?;
    let result = (|| -> anyhow::Result<f64> {
        let ipc = Ipc::new(&settings, "floor-world")?;
        let wake = ipc.listener(names::WORLD_WAKE)?;
        let mut nodes = Vec::with_capacity(n);
        for i in 0..n {
            let node = format!("f{i}");
            nodes.push((ipc.publisher(&names::sensors(&node))?, ipc.subscriber(&names::actuators(&node))?, ipc.notifier(&names::wake(&node))?));
        }
        let mut children = orchestrator::runtime::launch::Children::default();
        // This binary (`swarm-bench`, however it was started) as each echoing process.
        let exe = std::env::current_exe()?;
        for i in 0..n {
            let index = i.to_string();
            let args: [&std::ffi::OsStr; 3] = ["echo".as_ref(), settings_path.as_os_str(), index.as_ref()];
            children.spawn(&format!("f{i}"), &exe, &args, &dir.join(format!("f{i}.log")))?;
        }
        // Every process says ready; then ticks, each closed when all have answered it.
        let answered = |tick: u64, nodes: &[(swarm_link::Tx, swarm_link::Rx, swarm_link::Wake)], got: &mut Vec<bool>| -> anyhow::Result<()> {
            let deadline = Instant::now() + Duration::from_secs(120);
            while got.iter().any(|g| !g) {
                anyhow::ensure!(Instant::now() < deadline, "wake floor: {} of {n} processes never answered tick {tick}", got.iter().filter(|g| !**g).count());
                wake.wait(&ipc, Duration::from_millis(200))?;
                for (i, (_, rx, _)) in nodes.iter().enumerate() {
                    while let Some(a) = rx.try_recv::<ActuatorFrame>()? {
                        got[i] |= a.tick == tick;
                    }
                }
            }
            Ok(())
        };
        answered(READY_TICK, &nodes, &mut vec![false; n])?;
        let mut per_tick_ms = Vec::new();
        for _ in 0..repeats {
            let start = Instant::now();
            for tick in 0..ticks {
                for (tx, _, notify) in &nodes {
                    tx.send(&SensorFrame { tick, t_ns: tick * 100_000_000, gps: None, heading_rad: None, battery_fraction: 1.0, radio_delivered: Vec::new() })?;
                    notify.notify()?;
                }
                answered(tick, &nodes, &mut vec![false; n])?;
            }
            per_tick_ms.push(start.elapsed().as_secs_f64() * 1e3 / ticks as f64);
        }
        children.stop_all(Duration::from_secs(10));
        Ok(middle(per_tick_ms))
    })();
    std::fs::remove_dir_all(&dir).ok();
    settings.remove_run_files();
    result
}

/// One wake-up answered by another between two nodes, on `S`'s event: µs a round trip, the
/// median of `repeats` batches of `rounds`. The nodes are two threads, each with its own node
/// and its own mapping of the events' shared memory, as two processes have.
pub fn wake_round_trip<S: iceoryx2::service::Service>(label: &str, rounds: usize, repeats: usize) -> anyhow::Result<f64> {
    use iceoryx2::prelude::*;
    let dir = std::env::temp_dir().join(format!("bst-wake-{}-{label}", std::process::id()));
    let settings = swarm_link::IpcSettings::for_run(&format!("bst-wake-{}-{label}", std::process::id()), dir.clone(), 2);
    let result = (|| -> anyhow::Result<f64> {
        let config = settings.config()?;
        let ipc = |e: &dyn std::fmt::Debug| anyhow::anyhow!("iceoryx2: {e:?}");
        let event = |node: &Node<S>, name: &str| -> anyhow::Result<iceoryx2::service::port_factory::event::PortFactory<S>> {
            let name = ServiceName::new(&format!("{}/{name}", settings.run_id)).map_err(|e| ipc(&e))?;
            node.service_builder(&name).event().open_or_create().map_err(|e| ipc(&e))
        };
        let node = NodeBuilder::new().config(&config).create::<S>().map_err(|e| ipc(&e))?;
        let to_a = event(&node, "a")?.listener_builder().create().map_err(|e| ipc(&e))?;
        let bound = Duration::from_secs(20);
        std::thread::scope(|s| {
            let (ready, b_is_ready) = std::sync::mpsc::channel();
            let (config, event) = (&config, &event);
            let b_side = s.spawn(move || -> anyhow::Result<()> {
                let node = NodeBuilder::new().config(config).create::<S>().map_err(|e| ipc(&e))?;
                let to_b = event(&node, "b")?.listener_builder().create().map_err(|e| ipc(&e))?;
                let b_to_a = event(&node, "a")?.notifier_builder().create().map_err(|e| ipc(&e))?;
                ready.send(()).ok();
                for _ in 0..rounds * repeats {
                    anyhow::ensure!(to_b.timed_wait(|_| {}, bound).map_err(|e| ipc(&e))? > 0, "wake bench: a wake-up was lost");
                    b_to_a.notify().map_err(|e| ipc(&e))?;
                }
                Ok(())
            });
            b_is_ready.recv().map_err(|_| anyhow::anyhow!("wake bench: the other side failed"))?;
            let a_to_b = event(&node, "b")?.notifier_builder().create().map_err(|e| ipc(&e))?;
            let mut us = Vec::with_capacity(repeats);
            for _ in 0..repeats {
                let start = Instant::now();
                for _ in 0..rounds {
                    a_to_b.notify().map_err(|e| ipc(&e))?;
                    anyhow::ensure!(to_a.timed_wait(|_| {}, bound).map_err(|e| ipc(&e))? > 0, "wake bench: a wake-up was lost");
                }
                us.push(start.elapsed().as_secs_f64() * 1e6 / rounds as f64);
            }
            b_side.join().map_err(|_| anyhow::anyhow!("wake bench: the other side panicked"))??;
            Ok(middle(us))
        })
    })();
    std::fs::remove_dir_all(&dir).ok();
    settings.remove_run_files();
    result
}

/// The other end of [`wake_floor`]: a buoy's hardware link answering every cycle at once.
pub fn echo(settings_path: &std::path::Path, index: usize) -> anyhow::Result<()> {
    use agent::hal::Hardware;
    let settings: swarm_link::IpcSettings = swarm_link::process::read_config(settings_path)?;
    let mut hw = agent::hal::Emulated::open(&settings, &format!("f{index}"), index)?;
    while hw.next_cycle()?.is_some() {
        hw.command([0.0; 3], Vec::new(), &swarm_core::wire::Telemetry::default())?;
    }
    Ok(())
}
