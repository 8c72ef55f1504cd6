//! The one place a Burn backend is chosen.
//!
//! Backends are cargo features of this crate: `flex` (default, Burn's pure-Rust CPU backend),
//! `ndarray` (CPU), `wgpu` and `cuda` (GPU). [`select_device`] turns a name into a device and
//! refuses, with the feature to enable, a backend that was not compiled in.

use burn::tensor::Device;
use burn_dispatch::DispatchDevice;
use serde::Serialize;
use thiserror::Error;

/// Backends this build can run, in order of preference for the default.
pub const COMPILED: &[&str] = &[
    #[cfg(feature = "flex")]
    "flex",
    #[cfg(feature = "ndarray")]
    "ndarray",
    #[cfg(feature = "wgpu")]
    "wgpu",
    #[cfg(feature = "cuda")]
    "cuda",
];

/// Every backend name pbrl knows, compiled in or not.
pub const KNOWN: &[&str] = &["flex", "ndarray", "wgpu", "cuda"];

#[derive(Debug, Error, PartialEq, Eq)]
pub enum BackendError {
    #[error("unknown backend {0:?}; known backends: flex, ndarray, wgpu, cuda")]
    Unknown(String),
    #[error(
        "backend {name:?} is not compiled in (this build has: {compiled}); rebuild with \
         `--features {name}` (e.g. `cargo xtask reproduce --backend {name}`)"
    )]
    NotCompiled { name: String, compiled: String },
    #[error("no Burn backend is compiled in; enable one of the features flex, ndarray, wgpu, cuda")]
    None,
    #[error(
        "backend {name:?} is compiled in but its device cannot be opened: {why} (for wgpu \
         without a GPU, install a software Vulkan driver, e.g. Debian's mesa-vulkan-drivers)"
    )]
    Unavailable { name: String, why: String },
}

/// What a run records about where its networks ran.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct BackendInfo {
    pub backend: String,
    pub device: String,
    /// Threads the backend may use: 1 for the CPU backends as built here (no rayon feature).
    pub threads: usize,
}

/// Where a device's tensors live and which kernels compute on them: the one question pbrl-nn
/// asks of a device ([`kernels`]), so that every choice between two implementations follows
/// from one answer. Outside pbrl-nn nothing asks (`tests/architecture.rs` in pbrl-study checks the
/// sources): the learners go through [`crate::nets`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kernels {
    /// Burn's flex backend: host memory, and the matrix kernel ([`gemm`]) that
    /// [`crate::host_mlp`] calls directly, so its hand-written pass computes Burn's bits.
    Flex,
    /// Another CPU backend (ndarray): host memory, another matrix kernel.
    #[cfg_attr(not(feature = "ndarray"), allow(dead_code))]
    Host,
    /// A GPU backend: device memory, where batch-1 work costs a launch per operation.
    Gpu,
}

impl Kernels {
    /// Whether the tensors are in host memory (the custom host operations apply).
    pub(crate) fn host(self) -> bool {
        self != Kernels::Gpu
    }
}

/// The kernels of `device` (or of the device an autodiff device wraps).
pub(crate) fn kernels(device: &Device) -> Kernels {
    #[allow(unreachable_patterns)]
    match device.clone().inner().as_dispatch() {
        #[cfg(feature = "flex")]
        DispatchDevice::Flex(_) => Kernels::Flex,
        #[cfg(feature = "ndarray")]
        DispatchDevice::NdArray(_) => Kernels::Host,
        _ => Kernels::Gpu,
    }
}

/// Whether `device` keeps its tensors in host memory (a CPU backend).
pub(crate) fn is_host(device: &Device) -> bool {
    kernels(device).host()
}

/// Where small-batch work (acting one observation at a time, a learned reward per step) runs
/// when the networks train on `device`: `device` itself on a CPU backend; on a GPU backend the
/// first compiled CPU backend, because a batch-1 forward pass there costs a kernel launch and a
/// device-to-host copy per layer (`docs/benchmarks.md`, "Backends"). `None`: stay on `device`
/// (no CPU backend compiled in).
pub(crate) fn small_batch_device(device: &Device) -> Option<Device> {
    if is_host(device) {
        return None;
    }
    #[allow(unreachable_code)]
    {
        #[cfg(feature = "flex")]
        return Some(Device::flex());
        #[cfg(feature = "ndarray")]
        #[allow(deprecated)]
        return Some(Device::ndarray());
        None
    }
}

/// The floating-point kernel level of this CPU: the instruction sets that flex's kernels
/// (`gemm`, `macerator`) and its neighbours pick their code paths by at run time, e.g.
/// `x86_64 avx2+fma (no avx512f)`. Two machines at one level compute a cell bit for bit alike;
/// at two levels the same seed gives other last digits (another summation order), so a cell
/// records it (`meta.json`'s `kernels`) and the golden cells keep a set per level.
pub fn kernel_level() -> String {
    #[cfg(target_arch = "x86_64")]
    let level = if std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            "avx2+fma+avx512f"
        } else {
            "avx2+fma (no avx512f)"
        }
    } else {
        "baseline"
    };
    #[cfg(not(target_arch = "x86_64"))]
    let level = "baseline";
    format!("{} {level}", std::env::consts::ARCH)
}

/// The default backend of this build: the first of [`COMPILED`].
pub fn default_backend() -> Result<&'static str, BackendError> {
    COMPILED.first().copied().ok_or(BackendError::None)
}

/// The (non-autodiff) device of backend `name` (`None`: the default), with what to record.
pub fn select_device(name: Option<&str>) -> Result<(Device, BackendInfo), BackendError> {
    let name = match name {
        Some(n) => n,
        None => default_backend()?,
    };
    if !KNOWN.contains(&name) {
        return Err(BackendError::Unknown(name.to_string()));
    }
    if !COMPILED.contains(&name) {
        return Err(BackendError::NotCompiled {
            name: name.to_string(),
            compiled: COMPILED.join(", "),
        });
    }
    let device = make_device(name);
    // Opening a GPU device that is not there panics inside Burn; turn that into an error
    // naming the backend (the panic's own message is printed by the panic hook first).
    let described = std::panic::catch_unwind(|| describe(&device)).map_err(|e| {
        let why = e
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "the backend panicked".to_string());
        BackendError::Unavailable {
            name: name.to_string(),
            why,
        }
    })?;
    let info = BackendInfo {
        backend: name.to_string(),
        device: described,
        threads: 1,
    };
    Ok((device, info))
}

#[allow(unreachable_code, unused_variables)]
fn make_device(name: &str) -> Device {
    match name {
        #[cfg(feature = "flex")]
        "flex" => Device::flex(),
        #[cfg(feature = "ndarray")]
        #[allow(deprecated)]
        // upstream marks ndarray deprecated; the design keeps it selectable
        "ndarray" => Device::ndarray(),
        #[cfg(feature = "wgpu")]
        "wgpu" => Device::wgpu(burn::tensor::DeviceKind::DefaultDevice),
        #[cfg(feature = "cuda")]
        "cuda" => Device::cuda(0),
        other => unreachable!("{other} checked against COMPILED"),
    }
}

/// The device in words: Burn's name for it and, on a GPU backend, the adapter it opened (e.g.
/// `llvmpipe (LLVM 15.0.6, 256 bits)` for Mesa's software Vulkan driver). Opening the device
/// happens here, so a missing adapter fails at start, not in the middle of a run.
pub fn describe(device: &Device) -> String {
    #[cfg(any(feature = "wgpu", feature = "cuda"))]
    if let Some(id) = device.identity() {
        return format!("{device:?} on adapter {:?}", id.name);
    }
    format!("{device:?}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_and_missing_backends_are_named() {
        assert_eq!(
            select_device(Some("tpu")).unwrap_err(),
            BackendError::Unknown("tpu".into())
        );
        if !COMPILED.contains(&"cuda") {
            let e = select_device(Some("cuda")).unwrap_err().to_string();
            assert!(e.contains("--features cuda"), "{e}");
        }
        let (_, info) = select_device(None).unwrap();
        assert_eq!(info.backend, COMPILED[0]);
    }
}
