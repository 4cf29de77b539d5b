//! Mapping the `--device` flag to a Burn device: the only place that names a backend.

use anyhow::Result;
use burn::tensor::Device;

/// A device a binary can run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DeviceArg {
    /// Burn's pure-Rust CPU backend (flex).
    Flex,
    /// wgpu: a GPU through Vulkan/Metal/DX12, or Mesa's software Vulkan driver on a CPU
    /// (needs the `wgpu` cargo feature).
    Wgpu,
}

impl DeviceArg {
    /// The name `BURN_DEVICE` gives this backend.
    pub fn burn_name(self) -> &'static str {
        match self {
            DeviceArg::Flex => "flex",
            DeviceArg::Wgpu => "wgpu",
        }
    }

    /// Makes this backend Burn's `Device::default()`, unless the user set `BURN_DEVICE`.
    /// burn-optim 0.22.1 loads a saved optimizer state onto `Device::default()`, which is
    /// wgpu whenever the build has it: a resumed flex run would start wgpu for nothing.
    ///
    /// # Safety
    /// Sets an environment variable: call it first thing in `main`, before any other thread
    /// runs (`std::env::set_var`).
    pub unsafe fn make_default(self) {
        if std::env::var_os("BURN_DEVICE").is_none() {
            // SAFETY: the caller guarantees that no other thread runs.
            unsafe { std::env::set_var("BURN_DEVICE", self.burn_name()) };
        }
    }

    /// The Burn device.
    pub fn device(self) -> Result<Device> {
        match self {
            DeviceArg::Flex => Ok(Device::flex()),
            DeviceArg::Wgpu => wgpu_device(),
        }
    }
}

#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device> {
    Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice))
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device() -> Result<Device> {
    anyhow::bail!("this build has no wgpu backend: rebuild with `--features wgpu`")
}

/// The devices compiled into this build, for benchmarks.
pub fn available() -> Vec<DeviceArg> {
    let mut v = vec![DeviceArg::Flex];
    if cfg!(feature = "wgpu") {
        v.push(DeviceArg::Wgpu);
    }
    v
}

/// How the network runs (the `--engine` flag; see [`mrflow_learn::Engine`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum EngineArg {
    /// `fused` on the flex CPU device, `burn` elsewhere.
    Auto,
    /// Burn's tensor operations (and autodiff), on any device.
    Burn,
    /// The encoder and processor on the host: tile by tile in rollouts, with a hand-written
    /// backward pass in training; the flex device only.
    Fused,
}

impl From<EngineArg> for mrflow_learn::Engine {
    fn from(e: EngineArg) -> Self {
        match e {
            EngineArg::Auto => Self::Auto,
            EngineArg::Burn => Self::Burn,
            EngineArg::Fused => Self::Fused,
        }
    }
}
