//! Copies from device buffers to the host, once per render (never inside a frame's passes).

use super::{GpuContext, GpuError};

/// Maps `buffers` (each a MAP_READ staging buffer) and returns their bytes.
pub(crate) fn read_buffers(ctx: &GpuContext, buffers: &[&wgpu::Buffer]) -> Result<Vec<Vec<u8>>, GpuError> {
    let (tx, rx) = std::sync::mpsc::channel();
    for (k, b) in buffers.iter().enumerate() {
        let tx = tx.clone();
        b.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send((k, r));
        });
    }
    drop(tx);
    ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| GpuError::Readback(e.to_string()))?;
    for _ in 0..buffers.len() {
        let (_, r) = rx.recv().map_err(|e| GpuError::Readback(e.to_string()))?;
        r.map_err(|e| GpuError::Readback(e.to_string()))?;
    }
    buffers
        .iter()
        .map(|b| {
            let bytes = b.slice(..).get_mapped_range().map_err(|e| GpuError::Readback(e.to_string()))?.to_vec();
            b.unmap();
            Ok(bytes)
        })
        .collect()
}

/// A staging buffer for reading `size` bytes back.
pub(crate) fn staging(ctx: &GpuContext, label: &str, size: u64) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(4).next_multiple_of(4),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}
