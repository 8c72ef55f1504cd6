//! Called from the build scripts: [`rpath_mujoco`] by every crate that links MuJoCo into a
//! binary or test, [`git_commit`] by the crate whose results name the code that computed them.
//!
//! `mujoco-rs` links `libmujoco.so` from `MUJOCO_DYNAMIC_LINK_DIR` but leaves finding it at run
//! time to the loader. Cargo's `rustc-link-arg` reaches only the package that prints it, so each
//! package with executables embeds the directory as an rpath itself, through this one function:
//! `./target/release/pbrl` then runs without `LD_LIBRARY_PATH`.

/// Prints the `cargo::` lines that add `MUJOCO_DYNAMIC_LINK_DIR` to the executables' rpath.
pub fn rpath_mujoco() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR")
        && matches!(os.as_str(), "linux" | "macos")
    {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}

/// Sets `PBRL_COMMIT` for the crate: the checkout's commit (`git rev-parse --short=12 HEAD`),
/// with `-dirty` when tracked files differ from it, or `unknown` outside a git checkout. Re-run
/// when the checkout's HEAD, branch refs or index change (a commit, a checkout, `git add`); an
/// edit left unstaged after a build is not seen until one of those happens.
pub fn git_commit() {
    let manifest = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into());
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .arg("-C")
            .arg(&manifest)
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let commit = match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(head) => {
            let dirty = std::process::Command::new("git")
                .arg("-C")
                .arg(&manifest)
                .args(["diff", "--quiet", "HEAD", "--"])
                .status()
                .map(|s| !s.success())
                .unwrap_or(false);
            if dirty { format!("{head}-dirty") } else { head }
        }
        None => "unknown".to_string(),
    };
    if let Some(dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        for f in ["HEAD", "index", "refs/heads", "packed-refs"] {
            println!("cargo::rerun-if-changed={dir}/{f}");
        }
    }
    println!("cargo::rustc-env=PBRL_COMMIT={commit}");
}
