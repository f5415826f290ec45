//! `--on local`: the campaign's points on this machine, `jobs` of them side by side. Each run's
//! tick loop is lockstep and its outcome is judged on simulated time, so runs side by side give
//! the same digests as runs one at a time; how many the machine holds best is measured
//! (`orchestrator bench campaign`, docs/performance.md), not assumed from the core count.
//!
//! SIGINT or SIGTERM stops the campaign: no new point starts, the runs under way are asked to
//! stop (each leaves its summary, `interrupted`), and every finished point stays done; a later
//! `run` finishes the rest.

use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

use crate::file::{Campaign, Point};
use crate::point::State;

/// How often the pool looks at its runs: a campaign's bookkeeping, far from any run's tick.
const LOOK_EVERY: Duration = Duration::from_millis(200);

/// The points run or found done, and those that failed.
#[derive(Debug, Default)]
pub struct Ran {
    pub done: usize,
    pub failed: Vec<(usize, String)>,
    pub interrupted: bool,
}

struct Running<'a> {
    point: &'a Point,
    child: Child,
    attempt: u32,
    log: std::path::PathBuf,
    started: Instant,
    asked_to_stop: bool,
}

/// Runs every point not done yet, `jobs` at a time.
pub fn run(c: &Campaign, out: &Path, orchestrator: &Path, jobs: usize) -> anyhow::Result<Ran> {
    let mut ran = Ran::default();
    let mut queue: std::collections::VecDeque<(&Point, u32)> = std::collections::VecDeque::new();
    for p in &c.points {
        match p.state(c, out) {
            State::Done => ran.done += 1,
            _ => queue.push_back((p, 1)),
        }
    }
    let total = c.points.len();
    if ran.done > 0 {
        eprintln!("campaign {}: {} of {total} points done already", c.file.campaign.name, ran.done);
    }
    let tries = c.file.campaign.retries + 1;
    let mut running: Vec<Running> = Vec::new();
    let began = Instant::now();
    let first_done = ran.done;
    loop {
        let stopping = swarm_link::process::termination_requested();
        while !stopping && running.len() < jobs.max(1) {
            let Some((point, attempt)) = queue.pop_front() else { break };
            let (child, log) = match point.start(c, out, orchestrator, attempt) {
                Ok(started) => started,
                Err(e) => {
                    // The campaign cannot go on (the binary gone, the disk full): the runs under
                    // way are stopped, not left behind it.
                    stop(&mut running);
                    return Err(e);
                }
            };
            running.push(Running { point, child, attempt, log, started: Instant::now(), asked_to_stop: false });
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(LOOK_EVERY);
        let mut k = 0;
        while k < running.len() {
            if stopping && !running[k].asked_to_stop {
                // Asked once: each run stops at its next tick and writes its summary.
                let _ = kill(Pid::from_raw(running[k].child.id() as i32), Signal::SIGTERM);
                running[k].asked_to_stop = true;
            }
            let Some(_status) = running[k].child.try_wait()? else {
                k += 1;
                continue;
            };
            let r = running.swap_remove(k);
            if stopping {
                ran.interrupted = true;
                continue;
            }
            let p = r.point;
            match p.judge(out) {
                Ok(()) => {
                    ran.done += 1;
                    let left = total - ran.done - ran.failed.len();
                    // The pace so far, side by side as they run.
                    let per_point = began.elapsed().as_secs_f64() / (ran.done - first_done).max(1) as f64;
                    let eta = per_point * left as f64;
                    eprintln!("[{}/{total}] point {:04} ({}): completed in {:.0} s; {left} left, about {:.0} s", ran.done, p.index, p.describe(), r.started.elapsed().as_secs_f64(), eta);
                }
                Err(why) if r.attempt >= tries => {
                    eprintln!("point {:04} ({}): failed {tries} times, last: {why} (its log: {})", p.index, p.describe(), r.log.display());
                    p.give_up(c, out, tries, &why, &r.log)?;
                    ran.failed.push((p.index, why));
                }
                Err(why) => {
                    eprintln!("point {:04} ({}): try {} failed: {why}; trying again", p.index, p.describe(), r.attempt);
                    queue.push_front((p, r.attempt + 1));
                }
            }
        }
        if stopping && !running.is_empty() {
            eprintln!("campaign {}: stopping, waiting for {} run(s) to write their summaries", c.file.campaign.name, running.len());
        }
    }
    ran.interrupted |= swarm_link::process::termination_requested();
    Ok(ran)
}

/// Asks every run under way to stop and waits for each to write its summary and exit.
fn stop(running: &mut [Running]) {
    for r in running.iter() {
        let _ = kill(Pid::from_raw(r.child.id() as i32), Signal::SIGTERM);
    }
    for r in running.iter_mut() {
        let _ = r.child.wait();
    }
}
