//! `pbrl sweep --slurm` against a real SLURM: `munged`, `slurmctld` and `slurmd` started on
//! this machine with a generated `slurm.conf` in a scratch directory, a tiny study submitted as
//! a job array, one of its tasks cancelled while it runs, the study resubmitted, and every CSV
//! compared with a local sweep of the same study. The daemons are stopped by their process ids
//! whatever the outcome.
//!
//! Needs Debian's `slurm-wlm` and `munge`, and root (`slurmd` runs the jobs). Where they are
//! missing the test says so and returns, unless `PBRL_REQUIRE_SLURM=1` (`.ci/run` sets it after
//! installing them), where their absence is a failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::tiny_task;

const PBRL: &str = env!("CARGO_BIN_EXE_pbrl");

fn have(cmd: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {cmd}")])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn sbin(name: &str) -> String {
    for d in ["/usr/sbin", "/usr/bin", "/sbin"] {
        let p = Path::new(d).join(name);
        if p.is_file() {
            return p.to_string_lossy().to_string();
        }
    }
    name.to_string()
}

/// The daemons, stopped by process id when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Jobs first (a failed assertion can leave tasks running), then the daemons.
        if let Ok(o) = Command::new("squeue")
            .args(["-h", "-o", "%A"])
            .env("SLURM_CONF", &self.conf)
            .output()
        {
            let ids: Vec<String> = String::from_utf8_lossy(&o.stdout)
                .split_whitespace()
                .map(str::to_string)
                .collect();
            if !ids.is_empty() {
                let _ = Command::new("scancel")
                    .args(&ids)
                    .env("SLURM_CONF", &self.conf)
                    .status();
                std::thread::sleep(Duration::from_secs(1));
            }
        }
        for pid in ["slurmd.pid", "slurmctld.pid", "munge/munged.pid"] {
            if let Ok(p) = std::fs::read_to_string(self.dir.join(pid)) {
                let _ = Command::new("kill").arg(p.trim()).status();
            }
        }
    }
}

fn output(cmd: &mut Command) -> String {
    let o = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        o.status.success(),
        "{cmd:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).to_string()
}

fn start_cluster(dir: &Path) -> Cluster {
    let _ = std::fs::remove_dir_all(dir);
    for d in ["state", "spool", "log", "munge"] {
        std::fs::create_dir_all(dir.join(d)).unwrap();
    }
    let m = dir.join("munge");
    let key = m.join("munge.key");
    output(
        Command::new(sbin("mungekey"))
            .args(["--create", "--keyfile"])
            .arg(&key),
    );
    let conf = dir.join("slurm.conf");
    let cluster = Cluster {
        dir: dir.to_path_buf(),
        conf: conf.clone(),
    };
    output(
        Command::new(sbin("munged"))
            .arg(format!("--socket={}", m.join("munge.socket").display()))
            .arg(format!("--pid-file={}", m.join("munged.pid").display()))
            .arg(format!("--log-file={}", m.join("munged.log").display()))
            .arg(format!("--seed-file={}", m.join("seed").display()))
            .arg(format!("--key-file={}", key.display()))
            .arg("--force"),
    );
    // The node as slurmd sees it, with this host's name.
    let node = output(Command::new(sbin("slurmd")).arg("-C"));
    let node = node
        .lines()
        .find(|l| l.starts_with("NodeName="))
        .expect("slurmd -C prints the node")
        .to_string();
    let host = node
        .split_whitespace()
        .next()
        .and_then(|f| f.strip_prefix("NodeName="))
        .unwrap()
        .to_string();
    let d = dir.display();
    std::fs::write(
        &conf,
        format!(
            "ClusterName=pbrltest\nSlurmctldHost={host}\nSlurmUser=root\nSlurmdUser=root\n\
             AuthType=auth/munge\nAuthInfo=socket={d}/munge/munge.socket\nCredType=cred/munge\n\
             ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
             JobAcctGatherType=jobacct_gather/none\nReturnToService=2\nMpiDefault=none\n\
             SelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\n\
             StateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
             SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
             SlurmctldLogFile={d}/log/slurmctld.log\nSlurmdLogFile={d}/log/slurmd.log\n\
             SlurmctldPort=16917\nSlurmdPort=16918\nMaxArraySize=3\n{node} State=UNKNOWN\n\
             PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n"
        ),
    )
    .unwrap();
    output(
        Command::new(sbin("slurmctld"))
            .arg("-f")
            .arg(&conf)
            .arg("-i"),
    );
    output(Command::new(sbin("slurmd")).arg("-f").arg(&conf));
    // Up when the partition lists the node idle.
    let t = Instant::now();
    loop {
        let o = Command::new("sinfo")
            .args(["-h", "-o", "%t"])
            .env("SLURM_CONF", &conf)
            .output()
            .unwrap();
        if String::from_utf8_lossy(&o.stdout).contains("idle") {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "SLURM did not come up"
        );
        std::thread::sleep(Duration::from_millis(300));
    }
    cluster
}

/// Array task ids (`JOB_INDEX`) in the queue for `job` and their states.
fn queue(c: &Cluster, job: &str) -> Vec<(String, String)> {
    let o = Command::new("squeue")
        .args(["-h", "-r", "-j", job, "-o", "%i %t"])
        .env("SLURM_CONF", &c.conf)
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            Some((it.next()?.to_string(), it.next()?.to_string()))
        })
        .collect()
}

fn wait_gone(c: &Cluster, jobs: &[String]) {
    let t = Instant::now();
    while jobs.iter().any(|j| !queue(c, j).is_empty()) {
        assert!(
            t.elapsed() < Duration::from_secs(600),
            "jobs {jobs:?} never ended"
        );
        std::thread::sleep(Duration::from_millis(300));
    }
}

fn submit(c: &Cluster, study: &Path, out: &Path) -> (Vec<String>, String) {
    let o = Command::new(PBRL)
        .arg("sweep")
        .arg(study)
        .arg("--out")
        .arg(out)
        .args(["--slurm", "--max-parallel", "1"])
        .env("SLURM_CONF", &c.conf)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "submission failed:\n{err}");
    (
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .map(str::to_string)
            .collect(),
        err,
    )
}

fn csvs(root: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.join("cells")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "csv") && !p.ends_with("timing.csv") {
                out.push((
                    p.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn a_study_runs_as_a_slurm_array_resumes_after_a_cancel_and_matches_a_local_sweep() {
    let required = std::env::var("PBRL_REQUIRE_SLURM").is_ok_and(|v| v == "1");
    let root = Command::new("id")
        .arg("-u")
        .output()
        .map(|o| o.stdout == b"0\n");
    let missing: Vec<&str> = ["sbatch", "squeue", "scancel", "sinfo"]
        .into_iter()
        .filter(|c| !have(c))
        .chain(
            ["slurmctld", "slurmd", "munged", "mungekey"]
                .into_iter()
                .filter(|c| !Path::new(&sbin(c)).is_file()),
        )
        .collect();
    if !missing.is_empty() || root.as_ref().map_or(true, |r| !r) {
        let why = format!("missing {missing:?}, root: {root:?}");
        assert!(
            !required,
            "PBRL_REQUIRE_SLURM=1 but SLURM cannot run here: {why}"
        );
        eprintln!("SKIPPED: no SLURM to test against here ({why}); CI installs it");
        return;
    }
    let d = std::env::temp_dir().join(format!("pbrl-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let c = start_cluster(&d.join("cluster"));
    // Four independent cells (clean protocol): four array tasks.
    std::fs::write(
        d.join("task.toml"),
        pbrl_study::config::to_toml(&tiny_task("CartPole-v1")).unwrap(),
    )
    .unwrap();
    let study = d.join("study.toml");
    std::fs::write(
        &study,
        "name = \"s\"\nprotocol = \"clean\"\ntasks = [\"task.toml\"]\nepsilons = [0.0, 0.5]\n\
         seeds = [0, 1]\nbaseline = true\n",
    )
    .unwrap();
    let out = d.join("out");

    // A dry run writes the array and its script, and submits nothing.
    let o = Command::new(PBRL)
        .arg("sweep")
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .args(["--slurm", "--dry-run"])
        .env("SLURM_CONF", &c.conf)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let units = std::fs::read_to_string(out.join("slurm/units.tsv")).unwrap();
    assert_eq!(units.lines().count(), 5, "{units}");
    let script = std::fs::read_to_string(out.join("slurm/sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --requeue") && script.contains("#SBATCH --cpus-per-task=1"));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--array=0-3"));

    // Submit (MaxArraySize = 3: units 0–2 in one array, unit 3 in another, offset by 3), and
    // cancel the second task while it runs.
    let (jobs, _) = submit(&c, &study, &out);
    assert_eq!(jobs.len(), 3, "two arrays and the report job: {jobs:?}");
    let victim = format!("{}_1", jobs[0]);
    let t = Instant::now();
    loop {
        let q = queue(&c, &jobs[0]);
        if q.iter().any(|(id, st)| *id == victim && st == "R") {
            break;
        }
        assert!(
            q.iter().any(|(id, _)| *id == victim),
            "task {victim} ended before it could be cancelled: {q:?}"
        );
        assert!(t.elapsed() < Duration::from_secs(300), "{victim} never ran");
        std::thread::sleep(Duration::from_millis(50));
    }
    // Submitting again while the array is still queued or running is refused.
    let o = Command::new(PBRL)
        .arg("sweep")
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .arg("--slurm")
        .env("SLURM_CONF", &c.conf)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("still has"),
        "a second submission during the first: {err}"
    );
    output(
        Command::new("scancel")
            .arg(&victim)
            .env("SLURM_CONF", &c.conf),
    );
    wait_gone(&c, &jobs);
    let status = output(Command::new(PBRL).arg("status").arg(&out));
    assert!(status.contains("4 units of work: 3 done"), "{status}");
    assert!(
        status.contains("1: failed") || status.contains("1: missing"),
        "{status}"
    );

    // Resubmit: only the cancelled unit runs.
    let before: Vec<_> = csvs(&out);
    let (jobs, err) = submit(&c, &study, &out);
    assert!(err.contains("1 of 4 units"), "{err}");
    wait_gone(&c, &jobs);
    let status = output(Command::new(PBRL).arg("status").arg(&out));
    assert!(
        status.contains("4 done, 0 running, 0 failed, 0 missing"),
        "{status}"
    );
    let after = csvs(&out);
    for (p, bytes) in &before {
        if !p.starts_with("cells/CartPole-v1/eps-0/seed-1") {
            let now = after.iter().find(|(q, _)| q == p).expect("still there");
            assert_eq!(&now.1, bytes, "{} was recomputed", p.display());
        }
    }
    // The dependent job drew the figures and wrote the table.
    assert!(out.join("results.md").is_file() && out.join("figures/fig1.svg").is_file());

    // The same study swept locally gives the same bytes.
    let local = d.join("local");
    output(
        Command::new(PBRL)
            .arg("sweep")
            .arg(&study)
            .arg("--out")
            .arg(&local)
            .args(["--jobs", "2"]),
    );
    assert_eq!(csvs(&local), after);
    drop(c);
    let _ = std::fs::remove_dir_all(&d);
}
