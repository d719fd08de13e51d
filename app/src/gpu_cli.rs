//! The GPU renderer behind the CLI (`gsnav render --gpu`), and its benchmark
//! (`gsnav bench render --gpu`): a build without the `gpu` feature says so.

use anyhow::Result;
use gsnav_renderer::raster::{RenderOptions, RenderOutput};
use gsnav_renderer::{Camera, GaussianSet};

/// Which GPU path draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum GpuPath {
    /// The tile-based compute rasteriser.
    Compute,
    /// Depth-sorted instanced quads with fixed-function blending (WebGL2's path).
    Quads,
}

/// One render on the first adapter wgpu finds, and that adapter in words.
#[cfg(feature = "gpu")]
pub fn render(g: &GaussianSet, camera: &Camera, opts: &RenderOptions, path: GpuPath) -> Result<(RenderOutput, String)> {
    use gsnav_renderer::gpu::{ComputeRenderer, GpuContext, GpuGaussians, GpuLimits, QuadRenderer, QuadScene};
    let ctx = GpuContext::new(GpuLimits::Adapter)?;
    let out = match path {
        GpuPath::Compute => ComputeRenderer::new(&ctx)?.render(&ctx, &GpuGaussians::upload(&ctx, g, opts)?, camera, opts)?,
        GpuPath::Quads => QuadRenderer::new(&ctx)?.render(&ctx, &QuadScene::upload(&ctx, g, opts)?, camera, opts)?,
    };
    Ok((out, ctx.describe()))
}

#[cfg(not(feature = "gpu"))]
pub fn render(_: &GaussianSet, _: &Camera, _: &RenderOptions, _: GpuPath) -> Result<(RenderOutput, String)> {
    anyhow::bail!("--gpu: this gsnav was built without the `gpu` feature (cargo build --features gpu)")
}
