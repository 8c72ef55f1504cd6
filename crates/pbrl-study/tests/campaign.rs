//! A study trained on an offline campaign's labels (issue 34, item 3): `pbrl pairs` records the
//! campaign's pairs, its annotators' labels are written to a labels file as the page writes them
//! (the browser test, `label_browser.rs`, clicks them; here the store is written directly), and
//! `[teacher] kind = "campaign"` trains on them: each outer iteration on its share of the
//! labelled pairs in the file's order, "can't tell" dropped, the annotator's labels (not the
//! true returns) learned from. A bad campaign is refused when the study loads, with the file
//! and the pair named.

use pbrl_label::pairs::{Preference, read_pairs};
use pbrl_label::store::{Choice, LabelRecord, LabelStore, Side};
use std::path::{Path, PathBuf};
use std::process::Command;

const PBRL: &str = env!("CARGO_BIN_EXE_pbrl");

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-campaign-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn task(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/tasks")
        .join(file)
}

fn pbrl_pairs(dir: &Path, task: &str, count: usize, len: usize) -> PathBuf {
    let path = dir.join(format!("{task}.pairs"));
    let o = Command::new(PBRL)
        .args(["pairs", "--task", task, "--count", &count.to_string()])
        .args(["--len", &len.to_string(), "--seed", "4", "--out"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    path
}

/// `annotator`'s label of pair `id` as the page records it: shown with `a` on the left,
/// `choice` clicked.
fn record(id: &str, annotator: &str, choice: Choice, synthetic: Preference) -> LabelRecord {
    LabelRecord {
        pair: id.to_string(),
        annotator: annotator.to_string(),
        left: Side::A,
        choice,
        preference: choice.preference(Side::A),
        synthetic,
        ms: 900,
    }
}

fn study(dir: &Path, name: &str, task_file: &str, teacher: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(
        &path,
        format!(
            "name = \"{name}\"\nprotocol = \"clean\"\ntasks = [{:?}]\nepsilons = [0.0]\n\
             seeds = [0]\nbaseline = false\n[teacher]\nkind = \"campaign\"\n{teacher}\n\
             [overrides]\nouter_iterations = 3\nppo_iterations = 2\neval_episodes = 2\n\
             num_steps = 64\n",
            task(task_file)
        ),
    )
    .unwrap();
    path
}

fn sweep(study: &Path, out: &Path) -> std::process::Output {
    Command::new(PBRL)
        .arg("sweep")
        .arg(study)
        .arg("--out")
        .arg(out)
        .args(["--jobs", "1"])
        .output()
        .unwrap()
}

/// A column of a CSV file, by its header.
fn column(csv: &str, name: &str) -> Vec<String> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"));
    lines
        .map(|l| l.split(',').nth(i).unwrap().to_string())
        .collect()
}

#[test]
fn a_study_trains_on_an_offline_campaigns_labels_round_by_round() {
    let dir = scratch("train");
    let pairs = pbrl_pairs(&dir, "CartPole-v1", 14, 50);
    let records = read_pairs(&pairs).unwrap();
    // The pairs record what a reward model learns from.
    for p in &records {
        for s in [&p.a, &p.b] {
            assert_eq!(s.actions.len() + 1, s.obs.len());
            assert_eq!(s.rewards.iter().sum::<f64>(), s.ret);
        }
    }
    let decided: Vec<_> = records
        .iter()
        .filter(|p| p.synthetic != Preference::Equal)
        .collect();
    assert!(decided.len() >= 8, "{} decided pairs", decided.len());
    let labels = dir.join("labels.jsonl");
    let mut store = LabelStore::open(&labels).unwrap();
    // "oracle" labels the decided pairs as the true returns do, the first "can't tell";
    // "contrarian" labels them all the other way; "late" labels one pair only.
    for (k, p) in decided.iter().enumerate() {
        let agree = if p.synthetic == Preference::A {
            Choice::Left
        } else {
            Choice::Right
        };
        let disagree = if agree == Choice::Left {
            Choice::Right
        } else {
            Choice::Left
        };
        let mine = if k == 0 { Choice::CantTell } else { agree };
        store
            .append(record(&p.id, "oracle", mine, p.synthetic))
            .unwrap();
        store
            .append(record(&p.id, "contrarian", disagree, p.synthetic))
            .unwrap();
    }
    let used = decided.len() - 1;
    let mut runs = Vec::new();
    for (who, flips) in [("oracle", "0"), ("contrarian", "1")] {
        let s = study(
            &dir,
            who,
            "cartpole.toml",
            &format!("annotator = \"{who}\"\nlabels = {labels:?}\npairs = {pairs:?}"),
        );
        let out = dir.join(format!("out-{who}"));
        let o = sweep(&s, &out);
        assert!(
            o.status.success(),
            "{who}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let cell = out.join("cells/CartPole-v1/eps-0/seed-0");
        assert!(cell.join("DONE").is_file(), "{who}");
        let outer = std::fs::read_to_string(cell.join("outer.csv")).unwrap();
        let n = if who == "oracle" { used } else { decided.len() };
        // Each outer iteration trains on its share of the labelled pairs, in order.
        let want: Vec<String> = (0..3)
            .map(|d| {
                let r = pbrl_study::campaign::campaign_share(n, d, 3);
                (r.end - r.start).to_string()
            })
            .collect();
        assert_eq!(column(&outer, "pairs"), want, "{who}: {outer}");
        assert_eq!(column(&outer, "collected"), want, "{who}");
        // The annotator's labels are what the model learned: every one of the contrarian's
        // differs from the true-reward teacher's.
        for f in column(&outer, "effective_flip_rate") {
            assert_eq!(
                f.parse::<f64>().unwrap(),
                flips.parse::<f64>().unwrap(),
                "{who}"
            );
        }
        runs.push(std::fs::read(cell.join("ppo.csv")).unwrap());
    }
    assert_ne!(
        runs[0], runs[1],
        "the two annotators' labels trained the same agent"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_campaign_is_refused_with_its_file_and_pair_named() {
    let dir = scratch("bad");
    let cartpole = pbrl_pairs(&dir, "CartPole-v1", 4, 50);
    std::fs::create_dir_all(dir.join("short")).unwrap();
    // Acrobot's random episodes outlast 80 steps (CartPole's end sooner).
    let long = pbrl_pairs(&dir, "Acrobot-v1", 2, 80);
    let acrobot = pbrl_pairs(&dir.join("short"), "Acrobot-v1", 2, 50);
    let labels = dir.join("labels.jsonl");
    let mut store = LabelStore::open(&labels).unwrap();
    for p in read_pairs(&cartpole).unwrap() {
        store
            .append(record(&p.id, "ann", Choice::Left, p.synthetic))
            .unwrap();
    }
    let keys = |pairs: &Path, labels: &Path, who: &str| {
        format!("annotator = \"{who}\"\nlabels = {labels:?}\npairs = {pairs:?}")
    };
    // A hand-made pairs file without observations and actions (the page draws it; nothing
    // learns from it).
    let bare = dir.join("bare.pairs");
    let mut text = String::new();
    for p in read_pairs(&cartpole).unwrap() {
        let mut v: serde_json::Value = serde_json::to_value(&p).unwrap();
        for side in ["a", "b"] {
            for k in ["actions", "obs", "rewards"] {
                v[side].as_object_mut().unwrap().remove(k);
            }
        }
        text.push_str(&format!("{v}\n"));
    }
    std::fs::write(&bare, text).unwrap();
    let other_labels = dir.join("other.jsonl");
    {
        let mut s = LabelStore::open(&other_labels).unwrap();
        s.append(record("9-9", "ann", Choice::Left, Preference::A))
            .unwrap();
    }
    for (name, task_file, teacher, wanted) in [
        (
            "acrobot-pairs",
            "cartpole.toml",
            keys(&acrobot, &labels, "ann"),
            vec!["Acrobot-v1.pairs", "is of Acrobot-v1", "CartPole-v1"],
        ),
        (
            "bare",
            "cartpole.toml",
            keys(&bare, &labels, "ann"),
            vec!["bare.pairs", "without its observations and actions"],
        ),
        (
            "long",
            "acrobot.toml",
            keys(&long, &labels, "ann"),
            vec!["segment of 80 steps", "segment_len is 50"],
        ),
        (
            "nobody",
            "cartpole.toml",
            keys(&cartpole, &labels, "nobody"),
            vec!["labels.jsonl", "no label by \"nobody\""],
        ),
        (
            "other-campaign",
            "cartpole.toml",
            keys(&cartpole, &other_labels, "ann"),
            vec!["other.jsonl", "\"9-9\"", "another campaign"],
        ),
        (
            "normalised",
            "half_cheetah.toml",
            keys(&cartpole, &labels, "ann"),
            vec!["teacher.kind", "HalfCheetah-v4", "normalise"],
        ),
        (
            "no-pairs",
            "cartpole.toml",
            format!("annotator = \"ann\"\nlabels = {labels:?}"),
            vec!["teacher.pairs", "campaign"],
        ),
    ] {
        let s = study(&dir, name, task_file, &teacher);
        let o = sweep(&s, &dir.join(format!("out-{name}")));
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(!o.status.success(), "{name}: accepted");
        for w in wanted {
            assert!(err.contains(w), "{name}: {w:?} not in {err}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
