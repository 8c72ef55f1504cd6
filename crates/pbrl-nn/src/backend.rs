//! The one place a Burn backend is chosen.
//!
//! Backends are cargo features of this crate: `flex` (default, Burn's pure-Rust CPU backend),
//! `ndarray` (CPU), `wgpu` and `cuda` (GPU). [`select_device`] turns a name into a device and
//! refuses, with the feature to enable, a backend that was not compiled in.

use burn::tensor::Device;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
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
}

/// What a run records about where its networks ran.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct BackendInfo {
    pub backend: String,
    pub device: String,
    /// Threads the backend may use: 1 for the CPU backends as built here (no rayon feature).
    pub threads: usize,
}

/// Whether tensors live in host memory, so that [`crate::tanh`] may compute on them directly.
static HOST_BACKEND: AtomicBool = AtomicBool::new(true);

pub(crate) fn host_backend() -> bool {
    HOST_BACKEND.load(Ordering::Relaxed)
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
    let (device, host) = make_device(name);
    HOST_BACKEND.store(host, Ordering::Relaxed);
    let info = BackendInfo {
        backend: name.to_string(),
        device: format!("{device:?}"),
        threads: 1,
    };
    Ok((device, info))
}

#[allow(unreachable_code, unused_variables)]
fn make_device(name: &str) -> (Device, bool) {
    match name {
        #[cfg(feature = "flex")]
        "flex" => (Device::flex(), true),
        #[cfg(feature = "ndarray")]
        #[allow(deprecated)]
        // upstream marks ndarray deprecated; the design keeps it selectable
        "ndarray" => (Device::ndarray(), true),
        #[cfg(feature = "wgpu")]
        "wgpu" => (Device::wgpu(burn::tensor::DeviceKind::DefaultDevice), false),
        #[cfg(feature = "cuda")]
        "cuda" => (Device::cuda(0), false),
        other => unreachable!("{other} checked against COMPILED"),
    }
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
