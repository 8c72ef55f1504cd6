//! Called from the build script of every crate that links MuJoCo into a binary or test.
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
