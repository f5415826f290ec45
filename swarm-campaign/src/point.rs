//! One point of a campaign: an ordinary `orchestrator run` of the base scenario with the point's
//! settings and seed, into `points/NNNN/run/`, its attempts' output beside it. A point whose
//! completed summary matches its settings is done and never runs again; one that fails is
//! tried again (`[campaign] retries`), then reported with its log.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

use crate::file::{Campaign, Point};

/// Where a point stands, from its folder alone.
#[derive(Debug, Clone, PartialEq)]
pub enum State {
    /// Its run completed with these settings: never run again.
    Done,
    /// Every try failed: why (the last run's outcome, or that it left no summary), and its log.
    Failed { reason: String, log: PathBuf },
    /// Not run yet, or stopped before it completed, or run with other settings.
    Pending,
}

/// What a point's folder says it was run with: written before its first try, so that a point
/// whose settings changed is run again.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settings {
    pub scenario: String,
    pub settings: Vec<String>,
    pub seed: u64,
    pub until_s: Option<f64>,
    pub record: Option<String>,
}

/// Why the last try failed, kept once the retries are spent.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Failure {
    settings: Settings,
    tries: u32,
    reason: String,
    log: PathBuf,
}

impl Point {
    pub fn settings_of(&self, c: &Campaign) -> Settings {
        Settings {
            scenario: c.scenario.display().to_string(),
            settings: self.settings.iter().map(ToString::to_string).collect(),
            seed: self.seed,
            until_s: c.file.campaign.until_s,
            record: c.file.campaign.record.clone(),
        }
    }

    pub fn run_dir(&self, out: &Path) -> PathBuf {
        self.dir(out).join("run")
    }

    /// Its run's summary, as its folder holds it.
    pub fn summary(&self, out: &Path) -> Option<serde_json::Value> {
        read_json(&self.run_dir(out).join("summary.json"))
    }

    /// Its state, from its folder.
    pub fn state(&self, c: &Campaign, out: &Path) -> State {
        self.state_given(c, out, self.summary(out).as_ref())
    }

    /// Its state, from its folder and its run's `summary`, read once by the caller.
    pub fn state_given(&self, c: &Campaign, out: &Path, summary: Option<&serde_json::Value>) -> State {
        let settings = self.settings_of(c);
        let dir = self.dir(out);
        let recorded: Option<Settings> = read_json(&dir.join("point.json"));
        if recorded.as_ref() != Some(&settings) {
            return State::Pending;
        }
        if let Some(s) = summary
            && s["outcome"] == "completed"
            && s["seed"].as_u64() == Some(self.seed)
            && s["settings"].as_array().is_some_and(|a| a.iter().map(|v| v.as_str().unwrap_or_default()).eq(settings.settings.iter().map(String::as_str)))
        {
            return State::Done;
        }
        match read_json::<Failure>(&dir.join("failed.json")) {
            Some(f) if f.settings == settings => State::Failed { reason: f.reason, log: f.log },
            _ => State::Pending,
        }
    }

    /// `orchestrator run` of this point, its output into `log`.
    pub fn command(&self, c: &Campaign, out: &Path, orchestrator: &Path, log: &Path) -> std::io::Result<Command> {
        let mut cmd = Command::new(orchestrator);
        cmd.arg("run").arg(&c.scenario).arg("--out").arg(self.run_dir(out)).arg("--seed").arg(self.seed.to_string());
        for s in &self.settings {
            cmd.arg("--set").arg(s.to_string());
        }
        if let Some(u) = c.file.campaign.until_s {
            cmd.arg("--until").arg(format!("{u:?}"));
        }
        if let Some(r) = &c.file.campaign.record {
            cmd.arg("--record").arg(r);
        }
        let file = std::fs::OpenOptions::new().create(true).append(true).open(log)?;
        cmd.stdin(Stdio::null()).stdout(file.try_clone()?).stderr(file);
        // A campaign killed outright (SIGKILL, the OOM killer) takes its runs with it: each is
        // asked to stop and writes its summary, rather than running on unseen while a later
        // campaign starts its point again into the same folder.
        unsafe {
            std::os::unix::process::CommandExt::pre_exec(&mut cmd, || nix::sys::prctl::set_pdeathsig(Signal::SIGTERM).map_err(std::io::Error::from));
        }
        Ok(cmd)
    }

    /// Starts try `attempt` (from 1): its settings written first, its log `attempt-N.log`.
    pub fn start(&self, c: &Campaign, out: &Path, orchestrator: &Path, attempt: u32) -> anyhow::Result<(Child, PathBuf)> {
        let dir = self.dir(out);
        std::fs::create_dir_all(&dir)?;
        let _ = std::fs::remove_file(dir.join("failed.json"));
        std::fs::write(dir.join("point.json"), serde_json::to_string_pretty(&self.settings_of(c))?)?;
        let log = dir.join(format!("attempt-{attempt}.log"));
        let _ = std::fs::remove_file(&log);
        let child = self.command(c, out, orchestrator, &log)?.spawn().map_err(|e| anyhow::anyhow!("starting {}: {e}", orchestrator.display()))?;
        Ok((child, log))
    }

    /// After a try ended: done, or why not (the run's outcome, or that it left no summary).
    pub fn judge(&self, out: &Path) -> Result<(), String> {
        match self.summary(out) {
            Some(s) if s["outcome"] == "completed" => Ok(()),
            Some(s) => Err(s["outcome"].as_str().unwrap_or("no outcome").to_owned()),
            None => Err("the run left no summary".into()),
        }
    }

    /// The retries are spent: the failure kept, so that status and collect report it.
    pub fn give_up(&self, c: &Campaign, out: &Path, tries: u32, reason: &str, log: &Path) -> anyhow::Result<()> {
        let f = Failure { settings: self.settings_of(c), tries, reason: reason.to_owned(), log: log.to_owned() };
        std::fs::write(self.dir(out).join("failed.json"), serde_json::to_string_pretty(&f)?)?;
        Ok(())
    }

    /// `radio.loss=0.1 seed 2`.
    pub fn describe(&self) -> String {
        let s: Vec<String> = self.settings.iter().map(ToString::to_string).collect();
        if s.is_empty() { format!("seed {}", self.seed) } else { format!("{} seed {}", s.join(" "), self.seed) }
    }
}

pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// What one point's task does on a cluster (`orchestrator campaign point`): its tries in turn,
/// unless done already. Ok(true) done, Ok(false) failed and reported.
pub fn run_one(c: &Campaign, out: &Path, orchestrator: &Path, index: usize) -> anyhow::Result<bool> {
    let p = c.points.get(index).ok_or_else(|| anyhow::anyhow!("{}: no point {index} (it has {})", c.path.display(), c.points.len()))?;
    if p.state(c, out) == State::Done {
        eprintln!("point {index:04} ({}): done already", p.describe());
        return Ok(true);
    }
    let tries = c.file.campaign.retries + 1;
    for attempt in 1..=tries {
        let (mut child, log) = p.start(c, out, orchestrator, attempt)?;
        let status = wait_stopping(&mut child)?;
        if swarm_link::process::termination_requested() {
            anyhow::bail!("point {index:04} stopped (its run: {status})");
        }
        match p.judge(out) {
            Ok(()) => {
                eprintln!("point {index:04} ({}): completed", p.describe());
                return Ok(true);
            }
            Err(why) if attempt == tries => {
                eprintln!("point {index:04} ({}): failed {tries} times, last: {why} (its log: {})", p.describe(), log.display());
                p.give_up(c, out, tries, &why, &log)?;
                return Ok(false);
            }
            Err(why) => eprintln!("point {index:04} ({}): try {attempt} failed: {why}; trying again", p.describe()),
        }
    }
    Ok(false)
}

/// Waits for `child`, asking it to stop (SIGTERM) once this process is asked to.
pub fn wait_stopping(child: &mut Child) -> anyhow::Result<ExitStatus> {
    let mut asked = false;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(status);
        }
        if !asked && swarm_link::process::termination_requested() {
            let _ = kill(Pid::from_raw(child.id() as i32), Signal::SIGTERM);
            asked = true;
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A folder of the test's own, removed however the test ends.
    struct Scratch(PathBuf);

    impl std::ops::Deref for Scratch {
        type Target = Path;
        fn deref(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// A two-point campaign over quickstart, and a fresh folder for it.
    fn campaign(name: &str) -> (Campaign, Scratch) {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        let text = "[campaign]\nname = \"t\"\nscenario = \"quickstart.toml\"\nseeds = [1, 2]\n[[axis]]\nfield = \"radio.loss\"\nvalues = [0.1]\n".to_owned();
        let c = crate::file::parse(&dir.join("t.toml"), text).unwrap();
        let out = Scratch(std::env::temp_dir().join(format!("bst-campaign-state-{}-{name}", std::process::id())));
        let _ = std::fs::remove_dir_all(&out.0);
        (c, out)
    }

    fn write(path: &Path, text: &str) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    }

    /// What a completed run of point `p` writes, with `edit` made to it.
    fn completed(p: &Point, c: &Campaign, edit: impl FnOnce(&mut serde_json::Value)) -> String {
        let mut s = serde_json::json!({ "outcome": "completed", "seed": p.seed, "settings": p.settings_of(c).settings, "truth_digest": "ab" });
        edit(&mut s);
        s.to_string()
    }

    /// A point is done only when its folder says it ran to completion with its own settings and
    /// seed: garbage, a cut file, another point's summary or a forged field leave it to run again.
    #[test]
    fn only_a_completed_run_of_the_points_own_settings_is_done() {
        let (c, out) = campaign("forged");
        let p = &c.points[0];
        let (point, summary) = (p.dir(&out).join("point.json"), p.run_dir(&out).join("summary.json"));
        assert_eq!(p.state(&c, &out), State::Pending, "an empty folder");
        let own = serde_json::to_string(&p.settings_of(&c)).unwrap();
        write(&point, &own);
        write(&summary, &completed(p, &c, |_| {}));
        assert_eq!(p.state(&c, &out), State::Done);

        let cases: Vec<(&str, String, String)> = vec![
            ("point.json garbage", "\u{0}\u{ff}not json".into(), completed(p, &c, |_| {})),
            ("point.json cut", own[..own.len() / 2].into(), completed(p, &c, |_| {})),
            ("point.json of the other seed", serde_json::to_string(&c.points[1].settings_of(&c)).unwrap(), completed(p, &c, |_| {})),
            ("summary garbage", own.clone(), "{\"outcome\": \"compl".into()),
            ("summary empty", own.clone(), String::new()),
            ("still running", own.clone(), completed(p, &c, |s| s["outcome"] = "running".into())),
            ("another seed's run", own.clone(), completed(p, &c, |s| s["seed"] = 2.into())),
            ("other settings", own.clone(), completed(p, &c, |s| s["settings"] = serde_json::json!(["radio.loss=0.2"]))),
            ("no settings", own.clone(), completed(p, &c, |s| s["settings"] = serde_json::Value::Null)),
            ("one setting more", own.clone(), completed(p, &c, |s| s["settings"] = serde_json::json!(["radio.loss=0.1", "radio.range_m=5"]))),
        ];
        for (what, point_text, summary_text) in cases {
            write(&point, &point_text);
            write(&summary, &summary_text);
            assert_eq!(p.state(&c, &out), State::Pending, "{what}");
        }
        // A failure kept for other settings is not this point's.
        write(&point, &own);
        write(&summary, "");
        let log = p.dir(&out).join("attempt-2.log");
        std::fs::create_dir_all(c.points[1].dir(&out)).unwrap();
        c.points[1].give_up(&c, &out, 2, "crashed", &log).unwrap();
        std::fs::copy(c.points[1].dir(&out).join("failed.json"), p.dir(&out).join("failed.json")).unwrap();
        assert_eq!(p.state(&c, &out), State::Pending, "another point's failure");
        p.give_up(&c, &out, 2, "crashed", &log).unwrap();
        assert_eq!(p.state(&c, &out), State::Failed { reason: "crashed".into(), log });
    }

    /// A stand-in for `orchestrator run` in `out`: it counts its tries in `out/tries` and writes a
    /// summary of its arguments, completed from try `completes_at` on (0: never), `interrupted`
    /// before.
    fn stand_in(out: &Path, completes_at: u32) -> PathBuf {
        let script = out.join("orchestrator");
        write(
            &script,
            &format!(
                "#!/bin/sh\nrun=\"\"; seed=\"\"; sets=\"\"\nwhile [ $# -gt 0 ]; do case \"$1\" in --out) run=\"$2\"; shift;; --seed) seed=\"$2\"; shift;; --set) sets=\"$sets${{sets:+,}}\\\"$2\\\"\"; shift;; esac; shift; done\n\
                 n=$(cat {tries} 2>/dev/null || echo 0); n=$((n+1)); echo $n > {tries}\nmkdir -p \"$run\"\n\
                 if [ {completes_at} -gt 0 ] && [ $n -ge {completes_at} ]; then o=completed; else o=interrupted; fi\n\
                 echo \"{{\\\"outcome\\\": \\\"$o\\\", \\\"seed\\\": $seed, \\\"settings\\\": [$sets]}}\" > \"$run/summary.json\"\necho \"try $n: $o\"\n",
                tries = out.join("tries").display()
            ),
        );
        std::fs::set_permissions(&script, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
        script
    }

    fn tries(out: &Path) -> u32 {
        std::fs::read_to_string(out.join("tries")).map_or(0, |t| t.trim().parse().unwrap())
    }

    /// A point's task: tried until it completes, at most `retries` more times; done once, never
    /// again; reported with its last try's log when every try fails.
    #[test]
    fn a_point_is_tried_again_once_then_reported_and_never_run_once_done() {
        let (c, out) = campaign("tries");
        assert_eq!(c.file.campaign.retries, 1);
        assert_eq!((c.points[0].describe(), c.points[1].describe()), ("radio.loss=0.1 seed 1".to_owned(), "radio.loss=0.1 seed 2".to_owned()));
        let orchestrator = stand_in(&out, 2);
        assert!(run_one(&c, &out, &orchestrator, 0).unwrap(), "the second try completes");
        assert_eq!((tries(&out), c.points[0].state(&c, &out)), (2, State::Done));
        assert!(c.points[0].dir(&out).join("attempt-2.log").exists());
        assert!(run_one(&c, &out, &orchestrator, 0).unwrap(), "done already");
        assert_eq!(tries(&out), 2, "a point done ran again");
        assert!(run_one(&c, &out, &orchestrator, 2).is_err(), "a point the campaign does not have");

        let (c, out) = campaign("spent");
        let orchestrator = stand_in(&out, 0);
        assert!(!run_one(&c, &out, &orchestrator, 1).unwrap(), "every try failed");
        assert_eq!(tries(&out), 2, "one try and one retry");
        let log = c.points[1].dir(&out).join("attempt-2.log");
        assert_eq!(c.points[1].state(&c, &out), State::Failed { reason: "interrupted".into(), log: log.clone() });
        assert!(std::fs::read_to_string(&log).unwrap().contains("try 2: interrupted"));
    }
}
