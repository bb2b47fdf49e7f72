//! The burn device a [`DeviceKind`] names.

use anyhow::Result;
use burn::prelude::*;

use crate::config::DeviceKind;

/// The device of `kind`; an error saying how to build a GPU trainer when
/// this one has none.
pub fn select(kind: DeviceKind) -> Result<Device> {
    match kind {
        DeviceKind::Flex => Ok(Device::flex()),
        #[cfg(feature = "gpu")]
        DeviceKind::Wgpu => Ok(Device::wgpu(Default::default())),
        #[cfg(not(feature = "gpu"))]
        DeviceKind::Wgpu => anyhow::bail!(
            "this trainer was built without GPU support; rebuild with `cargo build --release -p dqrm-trainer --features gpu`"
        ),
    }
}

/// Whether `device` is the CPU backend (Flex), with or without autodiff:
/// the one whose kernels this trainer's own CPU code runs.
pub fn is_flex(device: &Device) -> bool {
    matches!(device.clone().inner().as_dispatch(), burn::backend::DispatchDevice::Flex(_))
}
