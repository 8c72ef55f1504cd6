fn main() {
    pbrl_build::rpath_mujoco();
    // The commit a benchmark run names (`benches/sac.rs`).
    pbrl_build::git_commit();
}
