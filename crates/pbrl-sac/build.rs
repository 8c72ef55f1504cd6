fn main() {
    pbrl_build::rpath_mujoco();
}
