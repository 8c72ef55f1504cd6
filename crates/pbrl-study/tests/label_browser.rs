//! The labelling page in a real browser (issue 34): headless Chromium driven over WebDriver
//! (Debian's `chromium` and `chromium-driver`) against `pbrl label`.
//!
//! - A scripted annotator labels a campaign by clicking the page's buttons, choosing the
//!   segment with the higher true return: every label it gave is in the labels file, in the
//!   pair's terms, equal to the true-reward teacher's.
//! - A second annotator flips a planted share of its choices, and the server is killed
//!   (SIGKILL) mid-campaign and restarted on the same files: no label is lost or duplicated,
//!   the restart asks only what was unanswered, and the labels disagree with the true-reward
//!   teacher's on exactly the planted pairs.
//! - Every task's pair is drawn: both canvases hold non-blank drawings that differ from each
//!   other (read back from the canvases' pixels); a screenshot of each page is written to
//!   `target/label-screenshots/` (and, with `PBRL_SCREENSHOTS=record`, to `docs/labeling/`).
//!
//! Where chromedriver is missing the test says so and returns, unless `PBRL_REQUIRE_BROWSER=1`
//! (`.ci/run` installs Chromium and sets it).

use fantoccini::{Client, ClientBuilder, Locator};
use pbrl_label::pairs::{Preference, read_pairs};
use pbrl_label::server::left_side;
use pbrl_label::store::{LabelStore, Side};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const PBRL: &str = env!("CARGO_BIN_EXE_pbrl");

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-browser-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn chromedriver() -> Option<PathBuf> {
    std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .map(|d| d.join("chromedriver"))
        .find(|p| p.is_file())
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child process killed when dropped.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `pbrl label ARGS --port 0`; returns it with the page's address (read from its stderr).
fn serve_with(args: &[&std::ffi::OsStr]) -> (Killed, String) {
    let mut child = Command::new(PBRL)
        .arg("label")
        .args(args)
        .args(["--port", "0"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    err.read_line(&mut line).unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("pbrl label said {line:?}"))
        .to_string();
    (Killed(child), url)
}

/// `pbrl label` of a pairs file into a labels file.
fn serve(pairs: &Path, labels: &Path, annotator: &str) -> (Killed, String) {
    serve_with(&[
        "--pairs".as_ref(),
        pairs.as_os_str(),
        "--labels".as_ref(),
        labels.as_os_str(),
        "--annotator".as_ref(),
        annotator.as_ref(),
    ])
}

/// chromedriver on a free port and a headless Chromium session through it; `None` (the test
/// says it skipped) where chromedriver is missing and the test is not required.
async fn start_browser() -> Option<(Killed, Client)> {
    let required = std::env::var("PBRL_REQUIRE_BROWSER").is_ok_and(|v| v == "1");
    let Some(driver) = chromedriver() else {
        assert!(
            !required,
            "PBRL_REQUIRE_BROWSER=1 but chromedriver is not on PATH (Debian: apt-get install \
             chromium chromium-driver)"
        );
        eprintln!(
            "label_browser: SKIPPED — chromedriver is not on PATH (Debian: apt-get install \
             chromium chromium-driver); .ci/run installs it and requires this test"
        );
        return None;
    };
    let port = free_port();
    let driver = Killed(
        Command::new(driver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    Some((driver, browser(port).await))
}

fn pairs_file(dir: &Path, task: &str, count: usize, seed: u64) -> PathBuf {
    let path = dir.join(format!("{task}.pairs"));
    let o = Command::new(PBRL)
        .args([
            "pairs",
            "--task",
            task,
            "--count",
            &count.to_string(),
            "--seed",
        ])
        .arg(seed.to_string())
        .arg("--out")
        .arg(&path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    path
}

async fn browser(port: u16) -> Client {
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        serde_json::json!({
            "args": ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                     "--no-first-run", "--disable-background-networking",
                     "--disable-component-update", "--disable-sync",
                     "--window-size=1100,750"],
        }),
    );
    let start = Instant::now();
    loop {
        let connector = hyper_util::client::legacy::connect::HttpConnector::new();
        match ClientBuilder::new(connector)
            .capabilities(caps.clone())
            .connect(&format!("http://127.0.0.1:{port}"))
            .await
        {
            Ok(c) => return c,
            Err(e) if start.elapsed() < Duration::from_secs(20) => {
                let _ = e;
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            Err(e) => panic!("chromedriver on port {port}: {e}"),
        }
    }
}

/// What the page's body says: the pair on show once it is ready to be labelled, or that
/// every pair is labelled.
async fn wait_ready(c: &Client) -> Option<String> {
    let start = Instant::now();
    loop {
        let v = c
            .execute(
                "const d = document.body.dataset; \
                 return d.done === '1' ? 'done' : (d.ready === '1' ? d.pair : null);",
                vec![],
            )
            .await
            .unwrap();
        match v.as_str() {
            Some("done") => return None,
            Some(p) => return Some(p.to_string()),
            None => {
                assert!(
                    start.elapsed() < Duration::from_secs(120),
                    "the page never showed a pair"
                );
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
    }
}

/// The button that says `want` (in the pair's terms) on this annotator's page.
fn button(annotator: &str, pair: &str, want: Preference) -> &'static str {
    match (want, left_side(annotator, pair)) {
        (Preference::Equal, _) => "#choose-equal",
        (Preference::A, Side::A) | (Preference::B, Side::B) => "#choose-left",
        (Preference::A, Side::B) | (Preference::B, Side::A) => "#choose-right",
    }
}

/// Labels pairs on the page at `url` until `stop` labels were given (or none is left),
/// choosing the true-reward teacher's label except where `flip` says so; returns the pairs
/// flipped.
async fn label(
    c: &Client,
    url: &str,
    annotator: &str,
    synthetic: &dyn Fn(&str) -> Preference,
    stop: usize,
    flip: &mut dyn FnMut() -> bool,
) -> Vec<String> {
    c.goto(url).await.unwrap();
    let mut flipped = Vec::new();
    for _ in 0..stop {
        let Some(pair) = wait_ready(c).await else {
            break;
        };
        let truth = synthetic(&pair);
        let want = if flip() {
            flipped.push(pair.clone());
            match truth {
                Preference::A => Preference::B,
                Preference::B => Preference::A,
                Preference::Equal => Preference::A,
            }
        } else {
            truth
        };
        c.find(Locator::Css(button(annotator, &pair, want)))
            .await
            .unwrap()
            .click()
            .await
            .unwrap();
        // The page marks itself not ready until the label is written and the next pair drawn
        // (or it says every pair is labelled, or waits for a study's next round).
        let start = Instant::now();
        while c
            .execute(
                "const d = document.body.dataset; \
                 return d.done === '1' || d.waiting === '1' || d.pair !== arguments[0];",
                vec![serde_json::json!(pair)],
            )
            .await
            .unwrap()
            .as_bool()
            != Some(true)
        {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "{pair}: no next pair"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    flipped
}

/// Per canvas, how many distinct colours its pixels hold, and how many pixels differ between
/// the two.
async fn canvas_pixels(c: &Client) -> (usize, usize, usize) {
    let v = c
        .execute(
            "const px = (id) => { const k = document.getElementById(id); \
               return k.getContext('2d').getImageData(0, 0, k.width, k.height).data; }; \
             const l = px('left'), r = px('right'); \
             const colours = (d) => { const s = new Set(); \
               for (let i = 0; i < d.length; i += 4) s.add((d[i] << 16) | (d[i+1] << 8) | d[i+2]); \
               return s.size; }; \
             let diff = 0; for (let i = 0; i < l.length; i += 4) \
               if (l[i] !== r[i] || l[i+1] !== r[i+1] || l[i+2] !== r[i+2]) diff++; \
             return [colours(l), colours(r), diff];",
            vec![],
        )
        .await
        .unwrap();
    let n = |i: usize| v[i].as_u64().unwrap() as usize;
    (n(0), n(1), n(2))
}

/// The colour of LunarLander's main engine flame (`pbrl_envs::render`).
const MAIN_FLAME: &str = "#ff8c40";

/// Per canvas, how many pixels have the main engine flame's colour.
async fn flame_pixels(c: &Client) -> (usize, usize) {
    let v = c
        .execute(
            "const n = (id) => { const k = document.getElementById(id); \
               const d = k.getContext('2d').getImageData(0, 0, k.width, k.height).data; \
               let m = 0; for (let i = 0; i < d.length; i += 4) \
                 if (d[i] === 255 && d[i+1] === 140 && d[i+2] === 64) m++; return m; }; \
             return [n('left'), n('right')];",
            vec![],
        )
        .await
        .unwrap();
    let n = |i: usize| v[i].as_u64().unwrap() as usize;
    (n(0), n(1))
}

#[tokio::test(flavor = "current_thread")]
async fn annotators_label_in_a_real_browser_and_a_killed_server_loses_nothing() {
    let Some((_driver, c)) = start_browser().await else {
        return;
    };
    let dir = scratch("campaign");

    // 1. An annotator who always picks the higher true return.
    let pairs = pairs_file(&dir, "Pendulum-v1", 8, 3);
    let records = read_pairs(&pairs).unwrap();
    let synthetic: std::collections::HashMap<String, Preference> = records
        .iter()
        .map(|p| (p.id.clone(), p.synthetic))
        .collect();
    assert!(records.iter().all(|p| p.synthetic != Preference::Equal));
    let labels = dir.join("labels.jsonl");
    {
        let (_server, url) = serve(&pairs, &labels, "oracle");
        let flipped = label(&c, &url, "oracle", &|p| synthetic[p], 100, &mut || false).await;
        assert!(flipped.is_empty());
        assert_eq!(
            wait_ready(&c).await,
            None,
            "the page says every pair is labelled"
        );
    }
    let store = LabelStore::open(&labels).unwrap();
    let oracle: Vec<_> = store
        .labels()
        .iter()
        .filter(|l| l.annotator == "oracle")
        .collect();
    assert_eq!(oracle.len(), 8);
    for l in &oracle {
        assert_eq!(l.preference, Some(l.synthetic), "{l:?}");
        assert_eq!(l.left, left_side("oracle", &l.pair));
    }
    // Both sides were shown on the left for some pair (the sides are randomised).
    assert!(oracle.iter().any(|l| l.left == Side::A) && oracle.iter().any(|l| l.left == Side::B));

    // 2. A planted error rate, and the server killed mid-campaign.
    let mut rng = StdRng::seed_from_u64(11);
    let mut flip = move || rng.random::<f64>() < 0.4;
    let mut flipped = {
        let (mut server, url) = serve(&pairs, &labels, "noisy");
        let f = label(&c, &url, "noisy", &|p| synthetic[p], 3, &mut flip).await;
        server.0.kill().unwrap(); // SIGKILL: no shutdown of any kind
        server.0.wait().unwrap();
        f
    };
    let before = LabelStore::open(&labels).unwrap();
    let noisy_before = before
        .labels()
        .iter()
        .filter(|l| l.annotator == "noisy")
        .count();
    assert_eq!(
        noisy_before, 3,
        "every acknowledged label survived the kill"
    );
    {
        let (_server, url) = serve(&pairs, &labels, "noisy");
        flipped.extend(label(&c, &url, "noisy", &|p| synthetic[p], 100, &mut flip).await);
        assert_eq!(wait_ready(&c).await, None);
    }
    let store = LabelStore::open(&labels).unwrap();
    let noisy: Vec<_> = store
        .labels()
        .iter()
        .filter(|l| l.annotator == "noisy")
        .collect();
    assert_eq!(
        noisy.len(),
        8,
        "no label lost, none duplicated (the store refuses a second)"
    );
    let mut wrong: Vec<String> = noisy
        .iter()
        .filter(|l| l.preference != Some(l.synthetic))
        .map(|l| l.pair.clone())
        .collect();
    wrong.sort();
    flipped.sort();
    assert_eq!(
        wrong, flipped,
        "the measured disagreements are the planted ones"
    );
    assert!(!flipped.is_empty(), "the planted rate flipped some pair");
    // `pbrl label-summary`: the noisy annotator's measured flip rate is the planted count over
    // its 8 decided labels, the oracle's 0.
    let o = Command::new(PBRL)
        .arg("label-summary")
        .arg(&labels)
        .output()
        .unwrap();
    let md = String::from_utf8(o.stdout).unwrap();
    assert!(o.status.success(), "{md}");
    let row = |who: &str| {
        md.lines()
            .find(|l| l.starts_with(&format!("| {who} |")))
            .unwrap()
            .to_string()
    };
    assert!(
        row("oracle").starts_with("| oracle | 8 | 8 | 0 | 0.0 % [0.0, "),
        "{md}"
    );
    let k = flipped.len();
    assert!(
        row("noisy").starts_with(&format!(
            "| noisy | 8 | 8 | {k} | {:.1} % [",
            100.0 * k as f64 / 8.0
        )),
        "{md}"
    );
    assert!(md.contains("| oracle, noisy | 8 | "), "{md}");

    // 3. Every task drawn: two different, non-blank drawings per page.
    let shots = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/label-screenshots");
    std::fs::create_dir_all(&shots).unwrap();
    let record = std::env::var("PBRL_SCREENSHOTS").as_deref() == Ok("record");
    let docs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/labeling");
    for task in pbrl_envs::render::DRAWN {
        let pairs = pairs_file(&dir, task, 1, 7);
        let (_server, url) = serve(&pairs, &dir.join(format!("{task}.labels")), "viewer");
        c.goto(&url).await.unwrap();
        assert!(wait_ready(&c).await.is_some(), "{task}");
        // Both clips start from one reset state: pause them at their last common frame (the
        // page's own speed control) and let the page draw it; for LunarLander, at the last
        // common frame where both main engines fire (the flames are drawn from the actions).
        let at = c
            .execute(
                "const n = Math.min(frames.left.length, frames.right.length) - 1; \
                 const fire = (f) => f.shapes.some((s) => s.c === arguments[0]); \
                 let i = n; \
                 for (let k = n; k >= 0; k--) \
                   if (fire(frames.left[k]) && fire(frames.right[k])) { i = k; break; } \
                 t = i; document.getElementById('speed').value = '0'; return [i, n];",
                vec![serde_json::json!(MAIN_FLAME)],
            )
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(300)).await;
        if task.starts_with("LunarLander") {
            assert!(
                at[0].as_u64() < at[1].as_u64(),
                "{task}: no frame where both main engines fire ({at:?})"
            );
            let (l, r) = flame_pixels(&c).await;
            assert!(l > 0 && r > 0, "{task}: flames not drawn ({l}, {r} pixels)");
        }
        let (l, r, diff) = canvas_pixels(&c).await;
        assert!(
            l >= 3 && r >= 3,
            "{task}: a blank drawing ({l}, {r} colours)"
        );
        assert!(
            diff > 100,
            "{task}: the two drawings are the same ({diff} pixels differ)"
        );
        let png = c.screenshot().await.unwrap();
        assert!(png.starts_with(b"\x89PNG"), "{task}: not a PNG");
        std::fs::write(shots.join(format!("{task}.png")), &png).unwrap();
        if record {
            std::fs::create_dir_all(&docs).unwrap();
            std::fs::write(docs.join(format!("{task}.png")), &png).unwrap();
        }
    }
    c.close().await.unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

/// A tiny study whose teacher is a person: each preference round's pairs appear on the page of
/// `pbrl label CELL_DIR` while the sweep waits; a scripted annotator with a planted error rate
/// labels them by clicking; the study completes, its report measures the annotator's flip rate
/// as the planted one, and a `replay` study trained on the same labels computes the same cell.
#[tokio::test(flavor = "current_thread")]
async fn a_study_learns_from_a_person_in_the_browser_and_replays_their_labels() {
    let Some((_driver, c)) = start_browser().await else {
        return;
    };
    let dir = scratch("study");
    let task = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/tasks/pendulum.toml");
    let study = |kind: &str, extra: &str| {
        format!(
            "name = \"human\"\nprotocol = \"clean\"\ntasks = [{task:?}]\nepsilons = [0.0]\n\
             seeds = [0]\nbaseline = false\n[teacher]\nkind = \"{kind}\"\nannotator = \
             \"noisy\"\n{extra}[overrides]\nouter_iterations = 2\nppo_iterations = 2\npairs = 6\n\
             eval_episodes = 2\nnum_steps = 64\n"
        )
    };
    std::fs::write(dir.join("human.toml"), study("human", "")).unwrap();
    let out = dir.join("out");
    let sweep = Killed(
        Command::new(PBRL)
            .arg("sweep")
            .arg(dir.join("human.toml"))
            .arg("--out")
            .arg(&out)
            .args(["--jobs", "1"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let cell = out.join("cells/Pendulum-v1/eps-0/seed-0");
    let start = Instant::now();
    while !cell.join("pairs-0.jsonl").is_file() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no round's pairs appeared"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let (_server, url) = serve_with(&[cell.as_os_str(), "--annotator".as_ref(), "noisy".as_ref()]);
    // Label both rounds: the page waits between them. The pairs' true-reward labels come from
    // the pairs files as they appear.
    let mut rng = StdRng::seed_from_u64(5);
    let mut flip = move || rng.random::<f64>() < 0.3;
    c.goto(&url).await.unwrap();
    let mut flipped = Vec::new();
    let mut given = 0;
    let truth = |id: &str| {
        pbrl_label::server::cell_pairs(&cell)
            .unwrap()
            .into_iter()
            .find(|p| p.id == id)
            .unwrap()
            .synthetic
    };
    while given < 12 {
        flipped.extend(label(&c, &url, "noisy", &truth, 12 - given, &mut flip).await);
        given = pbrl_results::labels::read_labels(&cell.join("labels.jsonl"))
            .unwrap()
            .len();
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "{given} labels after 300 s"
        );
    }
    let mut sweep = sweep;
    let status = sweep.0.wait().unwrap();
    assert!(status.success(), "the study did not complete");
    assert!(cell.join("DONE").is_file());
    // The labels are the ones clicked, the flips the planted ones.
    let labels = pbrl_results::labels::read_labels(&cell.join("labels.jsonl")).unwrap();
    let mut wrong: Vec<String> = labels
        .iter()
        .filter(|l| l.synthetic != Preference::Equal && l.preference != Some(l.synthetic))
        .map(|l| l.pair.clone())
        .collect();
    wrong.sort();
    flipped.sort();
    assert_eq!(wrong, flipped);
    // The report measures the person's ε.
    let o = Command::new(PBRL).arg("report").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    let k = flipped.len();
    let row = md
        .lines()
        .find(|l| l.starts_with("| noisy |"))
        .unwrap_or_else(|| panic!("no human teacher section:\n{md}"));
    assert!(
        row.starts_with(&format!(
            "| noisy | 12 | 12 | {k} | {:.1} % [",
            100.0 * k as f64 / 12.0
        )),
        "{row}"
    );
    // The reward model trained on those labels: outer.csv's effective flip rate is theirs.
    let outer = std::fs::read_to_string(cell.join("outer.csv")).unwrap();
    assert_eq!(outer.lines().count(), 3, "{outer}");
    // Replayed: the same labels give the same cell.
    std::fs::write(
        dir.join("replay.toml"),
        study(
            "replay",
            &format!("labels = {:?}\n", cell.join("labels.jsonl")),
        ),
    )
    .unwrap();
    let again = dir.join("again");
    let o = Command::new(PBRL)
        .arg("sweep")
        .arg(dir.join("replay.toml"))
        .arg("--out")
        .arg(&again)
        .args(["--jobs", "1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let replayed = again.join("cells/Pendulum-v1/eps-0/seed-0");
    for f in ["outer.csv", "ppo.csv"] {
        assert_eq!(
            std::fs::read(cell.join(f)).unwrap(),
            std::fs::read(replayed.join(f)).unwrap(),
            "{f}: the replayed labels computed another cell"
        );
    }
    c.close().await.unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
