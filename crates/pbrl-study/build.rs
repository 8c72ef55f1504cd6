fn main() {
    pbrl_build::rpath_mujoco();
    pbrl_build::git_commit();
}
