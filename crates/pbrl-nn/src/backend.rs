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

/// Whether `device` (or the device an autodiff device wraps) keeps its tensors in host memory:
/// a CPU backend, where [`crate::tanh`] computes on them directly and batch-1 inference is cheap.
pub fn is_host(device: &Device) -> bool {
    #[allow(unreachable_patterns)]
    match device.clone().inner().as_dispatch() {
        #[cfg(feature = "flex")]
        DispatchDevice::Flex(_) => true,
        #[cfg(feature = "ndarray")]
        DispatchDevice::NdArray(_) => true,
        _ => false,
    }
}

/// Whether `device` (or the device an autodiff device wraps) is the flex backend's: where
/// [`crate::host_mlp`]'s training pass computes exactly what Burn computes, so the learners
/// train on host copies there. On ndarray (another matrix kernel) they keep Burn's pass.
pub fn is_flex(device: &Device) -> bool {
    #[allow(unreachable_patterns)]
    match device.clone().inner().as_dispatch() {
        #[cfg(feature = "flex")]
        DispatchDevice::Flex(_) => true,
        _ => false,
    }
}

/// Where small-batch work (acting one observation at a time, a learned reward per step) runs
/// when the networks train on `device`: `device` itself on a CPU backend; on a GPU backend the
/// first compiled CPU backend, because a batch-1 forward pass there costs a kernel launch and a
/// device-to-host copy per layer (`docs/benchmarks.md`, "Backends"). `None`: stay on `device`
/// (no CPU backend compiled in).
pub fn small_batch_device(device: &Device) -> Option<Device> {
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

/// The default backend of this build: the first of [`COMPILED`].
pub fn default_backend() -> Result<&'static str, BackendError> {
    COMPILED.first().copied().ok_or(BackendError::None)
}

/// A benchmark's command line (`cargo xtask bench NAME -- ARGS`): the one parser every bench
/// of the workspace reads its flags with. Flags are `--name VALUE` or bare `--name`; a value
/// that does not parse stops the bench with a message naming the flag.
#[derive(Debug, Clone)]
pub struct BenchArgs {
    args: Vec<String>,
}

impl BenchArgs {
    /// The process's arguments.
    pub fn from_env() -> Self {
        Self::new(std::env::args().collect())
    }

    pub fn new(args: Vec<String>) -> Self {
        BenchArgs { args }
    }

    /// The value after `flag` (`--task ID` gives `ID`), if given.
    pub fn value(&self, flag: &str) -> Option<String> {
        self.args
            .iter()
            .position(|a| a == flag)
            .and_then(|i| self.args.get(i + 1))
            .cloned()
    }

    /// Whether the bare flag `flag` is given.
    pub fn flag(&self, flag: &str) -> bool {
        self.args.iter().any(|a| a == flag)
    }

    /// The value after `flag` parsed as a `T`, if given.
    pub fn parse<T: std::str::FromStr>(&self, flag: &str) -> Option<T> {
        self.value(flag).map(|v| {
            v.parse().unwrap_or_else(|_| {
                panic!(
                    "{flag} {v}: not a valid {}",
                    std::any::type_name::<T>()
                        .rsplit("::")
                        .next()
                        .unwrap_or("value")
                )
            })
        })
    }

    /// The value after `flag` parsed as a `T`, or `default`.
    pub fn parse_or<T: std::str::FromStr>(&self, flag: &str, default: T) -> T {
        self.parse(flag).unwrap_or(default)
    }

    /// The backends the bench measures: those named by `--backends a,b`, else every backend
    /// compiled in. A name not compiled in stops the bench saying which feature to enable.
    pub fn backends(&self) -> Vec<String> {
        match self.value("--backends") {
            None => COMPILED.iter().map(|s| s.to_string()).collect(),
            Some(list) => list
                .split(',')
                .map(|name| {
                    select_device(Some(name))
                        .map(|_| name.to_string())
                        .unwrap_or_else(|e| panic!("--backends: {e}"))
                })
                .collect(),
        }
    }

    /// The device of a bench that runs on one backend: the first of [`Self::backends`].
    pub fn device(&self) -> (Device, BackendInfo) {
        let first = self
            .backends()
            .into_iter()
            .next()
            .unwrap_or_else(|| panic!("{}", BackendError::None));
        select_device(Some(&first)).unwrap_or_else(|e| panic!("{e}"))
    }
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
