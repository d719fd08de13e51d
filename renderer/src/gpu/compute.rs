//! The tile-based compute rasteriser. Per view, in one command buffer and with no read-back
//! between passes:
//!
//! 1. `project`: cull and project every splat (its depth is the sort key);
//! 2. a stable radix sort of the splats by depth (4 passes of 8 bits);
//! 3. their tile counts in depth order, an exclusive scan, and `make_args`, which turns the
//!    total into the indirect dispatch sizes of every pass over the intersections;
//! 4. `emit`: the (tile, splat) intersections, in depth order;
//! 5. a stable radix sort by tile id (as many 8-bit passes as the tile count needs), so each
//!    tile's list stays in depth order, then each tile's range;
//! 6. `rasterise`: one workgroup per 16 x 16 tile.
//!
//! The intersection buffers have a capacity; a frame that needs more is drawn again with
//! buffers sized from the total it reported (read back with the images).

use super::frame::{FrameUniform, TILE};
use super::readback::{read_buffers, staging};
use super::upload::GpuGaussians;
use super::{GpuContext, GpuError};
use crate::camera::Camera;
use crate::raster::View;
use crate::raster::{RenderOptions, RenderOutput, RenderStats};
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use wgpu::util::DeviceExt as _;

const PARAMS_SLOT: u64 = 256;
const SCAN_BLOCK: u32 = 512;
const SORT_BLOCK: u32 = 1024;

/// `shaders/params.wgsl`'s `Params`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct PassParams {
    shift: u32,
    slot: u32,
    mode: u32,
    level: u32,
    cap: u32,
    tiles_x: u32,
    tiles: u32,
    pad: u32,
}

// Parameter slots.
const DEPTH_SORT: u64 = 0; // 4 passes
const TILE_SORT: u64 = 4; // 4 passes
const SCAN_DEPTH_HIST: u64 = 8; // 3 levels
const SCAN_TILE_HIST: u64 = 11; // 3 levels
const SCAN_COUNTS: u64 = 14; // 3 levels
const BIN: u64 = 17;
const SLOTS: u64 = 18;

// Offsets of `make_args`'s indirect dispatch sizes (bytes).
const ARGS_TILES_M: u64 = 0;
const ARGS_SORT_BLOCKS: u64 = 12;
const ARGS_SCAN: [u64; 3] = [24, 36, 48];
const ARGS_ADD: [u64; 2] = [60, 72];

fn ceil_div(a: u32, b: u32) -> u32 {
    a.div_ceil(b)
}

/// `groups` as a 2-D grid within 65,535 per dimension.
fn grid(groups: u32) -> (u32, u32) {
    if groups <= 65_535 { (groups, 1) } else { (65_535, ceil_div(groups, 65_535)) }
}

struct Pipelines {
    project: wgpu::ComputePipeline,
    histogram: wgpu::ComputePipeline,
    scatter: wgpu::ComputePipeline,
    scan_blocks: wgpu::ComputePipeline,
    add_sums: wgpu::ComputePipeline,
    gather_counts: wgpu::ComputePipeline,
    make_args: wgpu::ComputePipeline,
    emit: wgpu::ComputePipeline,
    tile_ranges: wgpu::ComputePipeline,
    rasterise: wgpu::ComputePipeline,
}

impl Pipelines {
    fn new(ctx: &GpuContext) -> Result<Self, GpuError> {
        let module = |label: &str, src: &str| {
            ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(label), source: wgpu::ShaderSource::Wgsl(src.into()) })
        };
        ctx.checked(|| {
            let project =
                module("gsnav project", concat!(include_str!("shaders/frame.wgsl"), include_str!("shaders/splat.wgsl"), include_str!("shaders/project.wgsl")));
            let sort = module("gsnav sort", concat!(include_str!("shaders/params.wgsl"), include_str!("shaders/sort.wgsl")));
            let scan = module("gsnav scan", concat!(include_str!("shaders/params.wgsl"), include_str!("shaders/scan.wgsl")));
            let bin = module("gsnav bin", concat!(include_str!("shaders/params.wgsl"), include_str!("shaders/bin.wgsl")));
            let raster = module("gsnav raster", concat!(include_str!("shaders/frame.wgsl"), include_str!("shaders/raster.wgsl")));
            let pipeline = |m: &wgpu::ShaderModule, entry: &str| {
                ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: None,
                    module: m,
                    entry_point: Some(entry),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    cache: None,
                })
            };
            Self {
                project: pipeline(&project, "project"),
                histogram: pipeline(&sort, "histogram"),
                scatter: pipeline(&sort, "scatter"),
                scan_blocks: pipeline(&scan, "scan_blocks"),
                add_sums: pipeline(&scan, "add_sums"),
                gather_counts: pipeline(&bin, "gather_counts"),
                make_args: pipeline(&bin, "make_args"),
                emit: pipeline(&bin, "emit"),
                tile_ranges: pipeline(&bin, "tile_ranges"),
                rasterise: pipeline(&raster, "rasterise"),
            }
        })
    }
}

/// Buffers sized for a number of splats, intersections, pixels and tiles.
struct Work {
    splats: u32,
    cap: u32,
    pixels: u32,
    tiles: u32,
    proj_f: wgpu::Buffer,
    proj_u: wgpu::Buffer,
    keys: [wgpu::Buffer; 2],
    vals: [wgpu::Buffer; 2],
    counts: wgpu::Buffer,
    offsets: wgpu::Buffer,
    hist: wgpu::Buffer,
    sums: [wgpu::Buffer; 3],
    ikeys: [wgpu::Buffer; 2],
    ivals: [wgpu::Buffer; 2],
    ranges: wgpu::Buffer,
    out_colour: wgpu::Buffer,
    out_depth: wgpu::Buffer,
}

impl Work {
    fn new(ctx: &GpuContext, splats: u32, cap: u32, pixels: u32, tiles: u32) -> Result<Self, GpuError> {
        let hist_len = 256 * ceil_div(splats.max(cap), SORT_BLOCK);
        let scan_len = hist_len.max(splats);
        let s1 = ceil_div(scan_len, SCAN_BLOCK).max(1);
        let s2 = ceil_div(s1, SCAN_BLOCK).max(1);
        let sizes: [(&'static str, u64); 8] = [
            ("the projected splats", u64::from(splats) * 48),
            ("the splats' tile rectangles", u64::from(splats) * 16),
            ("the sort keys", u64::from(splats) * 4),
            ("the radix histograms", u64::from(hist_len) * 4),
            ("the tile intersections", u64::from(cap) * 4),
            ("the tile ranges", u64::from(tiles) * 8),
            ("the colour output", u64::from(pixels) * 16),
            ("the depth output", u64::from(pixels) * 8),
        ];
        for (what, bytes) in sizes {
            ctx.check_binding(what, bytes)?;
        }
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let make = |label: &str, bytes: u64| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: bytes.max(16), usage: storage, mapped_at_creation: false })
        };
        let n4 = u64::from(splats) * 4;
        let c4 = u64::from(cap) * 4;
        ctx.checked(|| Self {
            splats,
            cap,
            pixels,
            tiles,
            proj_f: make("proj_f", u64::from(splats) * 48),
            proj_u: make("proj_u", u64::from(splats) * 16),
            keys: [make("keys_a", n4), make("keys_b", n4)],
            vals: [make("vals_a", n4), make("vals_b", n4)],
            counts: make("counts", n4),
            offsets: make("offsets", n4),
            hist: make("hist", u64::from(hist_len) * 4),
            sums: [make("sums1", u64::from(s1) * 4), make("sums2", u64::from(s2) * 4), make("sums3", 16)],
            ikeys: [make("ikeys_a", c4), make("ikeys_b", c4)],
            ivals: [make("ivals_a", c4), make("ivals_b", c4)],
            ranges: make("ranges", u64::from(tiles) * 8),
            out_colour: make("out_colour", u64::from(pixels) * 16),
            out_depth: make("out_depth", u64::from(pixels) * 8),
        })
    }

    fn fits(&self, splats: u32, cap: u32, pixels: u32, tiles: u32) -> bool {
        self.splats >= splats && self.cap >= cap && self.pixels >= pixels && self.tiles >= tiles
    }
}

/// How a pass over a dynamic length is dispatched.
#[derive(Clone, Copy)]
enum Groups {
    Direct(u32),
    Indirect(u64),
}

/// The largest intersection capacity: three scan levels of 512 cover the tile sort's
/// histogram (256 digits per 1024 intersections) up to 2^29 intersections.
const MAX_CAP: u32 = 1 << 29;

// States of a frame's counters on their way back to the host.
const IDLE: u8 = 0;
const COPIED: u8 = 1;
const MAPPING: u8 = 2;
const MAPPED: u8 = 3;

/// A staging buffer that brings one frame's counters back without anyone waiting: the copy
/// is encoded with the frame, the mapping asked for at the next frame (after the caller has
/// submitted this one), and read whenever it has completed.
struct Feedback {
    buffer: wgpu::Buffer,
    state: Arc<AtomicU8>,
}

/// The compute rasteriser with its pipelines and reusable buffers.
pub struct ComputeRenderer {
    pipelines: Pipelines,
    work: Option<Work>,
    params: wgpu::Buffer,
    count: wgpu::Buffer,
    args: wgpu::Buffer,
    stats: wgpu::Buffer,
    feedback: Vec<Feedback>,
    /// Intersection capacity for the next frame (grown from what frames needed).
    cap: u32,
    /// The most intersections a frame drawn without read-back reported needing.
    last_needed: u32,
}

impl std::fmt::Debug for ComputeRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ComputeRenderer").field("cap", &self.cap).finish_non_exhaustive()
    }
}

impl ComputeRenderer {
    pub fn new(ctx: &GpuContext) -> Result<Self, GpuError> {
        let pipelines = Pipelines::new(ctx)?;
        let buffer = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false })
        };
        let copy = wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC;
        Ok(Self {
            pipelines,
            work: None,
            params: buffer("params", SLOTS * PARAMS_SLOT, wgpu::BufferUsages::UNIFORM | copy),
            count: buffer("count", 16, wgpu::BufferUsages::STORAGE | copy),
            args: buffer("args", 128, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::INDIRECT | copy),
            stats: buffer("stats", 16, wgpu::BufferUsages::STORAGE | copy),
            feedback: (0..3).map(|_| Feedback { buffer: staging(ctx, "frame counters", 16), state: Arc::new(AtomicU8::new(IDLE)) }).collect(),
            cap: 1 << 16,
            last_needed: 0,
        })
    }

    /// The largest intersection capacity this device's bindings allow.
    fn max_cap(ctx: &GpuContext) -> u32 {
        (ctx.max_binding_bytes() / 4).min(u64::from(MAX_CAP)) as u32
    }

    /// Reads the counters of earlier frames that have come back (never waits), and grows the
    /// intersection capacity when one of them needed more than it had.
    fn collect_feedback(&mut self, ctx: &GpuContext) {
        for fb in &self.feedback {
            if fb.state.load(Ordering::Acquire) == COPIED {
                fb.state.store(MAPPING, Ordering::Release);
                let state = Arc::clone(&fb.state);
                fb.buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| state.store(if r.is_ok() { MAPPED } else { IDLE }, Ordering::Release));
            }
        }
        let _ = ctx.device.poll(wgpu::PollType::Poll);
        for fb in &self.feedback {
            if fb.state.load(Ordering::Acquire) == MAPPED {
                let needed = fb.buffer.slice(..).get_mapped_range().ok().and_then(|b| b.get(8..12).map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]])));
                fb.buffer.unmap();
                fb.state.store(IDLE, Ordering::Release);
                if let Some(needed) = needed {
                    self.last_needed = self.last_needed.max(needed);
                    if needed > self.cap {
                        self.cap = needed.saturating_add(needed / 4).min(Self::max_cap(ctx));
                    }
                }
            }
        }
    }

    /// The most intersections a frame drawn without read-back ([`Self::draw`],
    /// [`Self::encode_commands`]) has been seen to need; above [`Self::capacity`], those
    /// frames lost splats until the buffers grew (the frame after next).
    #[must_use]
    pub fn last_needed(&self) -> u32 {
        self.last_needed
    }

    /// Renders `g` through `camera` and reads the outputs back: the CPU renderer's colour,
    /// opacity, accumulated and expected depth for the same inputs (not its optional outputs:
    /// dominant ids, labels, backward state).
    pub fn render(&mut self, ctx: &GpuContext, g: &GpuGaussians, camera: &Camera, opts: &RenderOptions) -> Result<RenderOutput, GpuError> {
        let (views, width, height) = views_of(camera)?;
        for _attempt in 0..3 {
            let cmd = self.encode(ctx, g, &views, width, opts)?;
            ctx.checked(|| ctx.queue.submit([cmd]))?;
            let (out, needed) = self.read(ctx, g, width, height, opts)?;
            if needed <= self.cap {
                return Ok(out);
            }
            // The tile lists did not fit: draw again with room for them, if the device allows.
            let max_cap = Self::max_cap(ctx);
            if needed > max_cap {
                return Err(GpuError::TooLarge { what: "the tile intersections", needed_bytes: u64::from(needed) * 4, limit_bytes: u64::from(max_cap) * 4 });
            }
            self.cap = needed.saturating_add(needed / 4).min(max_cap);
        }
        Err(GpuError::Readback("the tile intersections kept outgrowing their buffers".into()))
    }

    /// Draws a frame into the renderer's output buffers and submits it, without reading
    /// anything back (a viewer's frame, a benchmark). A frame that needs more tile
    /// intersections than the buffers hold loses the farthest ones (in depth order over the
    /// whole image); its counters come back without waiting and the buffers grow for the
    /// frames after ([`Self::last_needed`]; [`Self::reserve`] avoids it).
    pub fn draw(&mut self, ctx: &GpuContext, g: &GpuGaussians, camera: &Camera, opts: &RenderOptions) -> Result<(u32, u32), GpuError> {
        let (views, width, height) = views_of(camera)?;
        let cmd = self.encode(ctx, g, &views, width, opts)?;
        ctx.checked(|| ctx.queue.submit([cmd]))?;
        Ok((width, height))
    }

    /// Waits until every submitted frame has finished on the device.
    pub fn finish(ctx: &GpuContext) -> Result<(), GpuError> {
        ctx.device.poll(wgpu::PollType::wait_indefinitely()).map(|_| ()).map_err(|e| GpuError::Readback(e.to_string()))
    }

    /// The intersection capacity frames are drawn with.
    #[must_use]
    pub fn capacity(&self) -> u32 {
        self.cap
    }

    /// Grows the intersection buffers for frames with up to `intersections` (a viewer that
    /// knows its scene reserves once instead of growing on the first frames).
    pub fn reserve(&mut self, intersections: u32) {
        self.cap = self.cap.max(intersections.min(MAX_CAP));
    }

    fn ensure_work(&mut self, ctx: &GpuContext, splats: u32, pixels: u32, tiles: u32) -> Result<(), GpuError> {
        self.cap = self.cap.min(Self::max_cap(ctx));
        if self.work.as_ref().is_some_and(|w| w.fits(splats, self.cap, pixels, tiles)) {
            return Ok(());
        }
        let old = self.work.take();
        let grow = |have: Option<u32>, want: u32| have.map_or(want, |h| h.max(want));
        self.work = Some(Work::new(
            ctx,
            grow(old.as_ref().map(|w| w.splats), splats).max(1),
            grow(old.as_ref().map(|w| w.cap), self.cap),
            grow(old.as_ref().map(|w| w.pixels), pixels),
            grow(old.as_ref().map(|w| w.tiles), tiles).max(1),
        )?);
        Ok(())
    }

    /// The commands of one frame (for a caller that submits them with its own, as egui's
    /// paint callback does); the output stays in [`Self::colour_buffer`].
    pub fn encode_commands(&mut self, ctx: &GpuContext, g: &GpuGaussians, camera: &Camera, opts: &RenderOptions) -> Result<wgpu::CommandBuffer, GpuError> {
        let (views, width, _) = views_of(camera)?;
        self.encode(ctx, g, &views, width, opts)
    }

    /// The colour output of the last frame encoded: per pixel, row-major, colour with the
    /// background and the opacity (`vec4<f32>`).
    #[must_use]
    pub fn colour_buffer(&self) -> Option<&wgpu::Buffer> {
        self.work.as_ref().map(|w| &w.out_colour)
    }

    fn encode(&mut self, ctx: &GpuContext, g: &GpuGaussians, views: &[View], stride: u32, opts: &RenderOptions) -> Result<wgpu::CommandBuffer, GpuError> {
        opts.validate()?;
        if opts.dominant_id || opts.semantic || opts.keep_backward_state {
            return Err(GpuError::Unsupported("dominant ids, labels or backward state (use the CPU renderer)"));
        }
        if opts.smooth_cutoff != g.smooth_cutoff {
            return Err(
                crate::raster::RenderError::Option { name: "smooth_cutoff", why: "differs from the options the Gaussians were uploaded with".into() }.into()
            );
        }
        self.collect_feedback(ctx);
        let n = g.len;
        let (vw, vh) = views.first().map_or((0, 0), View::size);
        let tiles_x = vw.div_ceil(TILE);
        let too_large = |what| GpuError::TooLarge { what, needed_bytes: u64::from(stride) * u64::from(vh) * 16, limit_bytes: u64::from(u32::MAX) };
        let tiles = tiles_x.checked_mul(vh.div_ceil(TILE)).ok_or_else(|| too_large("the tile ranges"))?;
        let pixels = stride.checked_mul(vh).ok_or_else(|| too_large("the image"))?;
        self.ensure_work(ctx, n, pixels, tiles)?;
        let cap = self.cap;
        let Some(w) = self.work.as_ref() else { return Err(GpuError::Readback("no work buffers".into())) };
        // Parameters of every pass of this frame.
        let mut params = vec![PassParams::default(); SLOTS as usize];
        for (k, p) in params.iter_mut().enumerate() {
            *p = PassParams { cap, tiles_x, tiles, ..PassParams::default() };
            let k = k as u64;
            match k {
                0..4 => (p.shift, p.slot) = ((k as u32) * 8, 0),
                4..8 => (p.shift, p.slot) = (((k - 4) as u32) * 8, 1),
                8..11 => (p.slot, p.mode, p.level) = (0, 1, (k - 8) as u32),
                11..14 => (p.slot, p.mode, p.level) = (1, 1, (k - 11) as u32),
                14..17 => (p.slot, p.mode, p.level) = (0, 0, (k - 14) as u32),
                _ => {}
            }
        }
        let mut bytes = vec![0u8; (SLOTS * PARAMS_SLOT) as usize];
        for (k, p) in params.iter().enumerate() {
            let at = k * PARAMS_SLOT as usize;
            bytes[at..at + 32].copy_from_slice(bytemuck::bytes_of(p));
        }
        ctx.checked(|| {
            ctx.queue.write_buffer(&self.params, 0, &bytes);
            ctx.queue.write_buffer(&self.count, 0, bytemuck::cast_slice(&[n, 0u32, 0, 0]));
            ctx.queue.write_buffer(&self.stats, 0, bytemuck::cast_slice(&[0u32; 4]));
        })?;
        let frames: Vec<u8> = views
            .iter()
            .enumerate()
            .flat_map(|(k, v)| {
                let f = FrameUniform::new(v, opts, n, g.sh_degree, g.coeffs, k as u32 * vw, stride);
                let mut slot = bytemuck::bytes_of(&f).to_vec();
                slot.resize(PARAMS_SLOT as usize, 0);
                slot
            })
            .collect();
        let frame_buf = ctx.checked(|| {
            ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some("frames"), contents: &frames, usage: wgpu::BufferUsages::UNIFORM })
        })?;
        // This frame's counters come back through an idle staging buffer, if one is free.
        let feedback = self.feedback.iter().find(|f| f.state.load(Ordering::Acquire) == IDLE).map(|f| {
            f.state.store(COPIED, Ordering::Release);
            &f.buffer
        });
        let tile_passes = {
            let bits = if tiles <= 1 { 0 } else { 32 - (tiles - 1).leading_zeros() };
            bits.div_ceil(8)
        };
        ctx.checked(|| {
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("gsnav frame") });
            for k in 0..views.len() {
                enc.clear_buffer(&w.ranges, 0, None);
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("gsnav view"), timestamp_writes: None });
                let frame = wgpu::BufferBinding {
                    buffer: &frame_buf,
                    offset: k as u64 * PARAMS_SLOT,
                    size: wgpu::BufferSize::new(std::mem::size_of::<FrameUniform>() as u64),
                };
                self.dispatch(
                    ctx,
                    &mut pass,
                    &self.pipelines.project,
                    &[
                        (0, wgpu::BindingResource::Buffer(frame.clone())),
                        (1, g.geometry.as_entire_binding()),
                        (2, g.sh.as_entire_binding()),
                        (3, w.proj_f.as_entire_binding()),
                        (4, w.proj_u.as_entire_binding()),
                        (5, w.keys[0].as_entire_binding()),
                        (6, w.vals[0].as_entire_binding()),
                        (7, w.counts.as_entire_binding()),
                    ],
                    Groups::Direct(ceil_div(n, 256)),
                );
                // 2. Depth sort over the n splats (4 passes: the result is back in [0]).
                let n_blocks = ceil_div(n, SORT_BLOCK);
                let hist_len = 256 * n_blocks;
                let scan_groups = scan_sizes(hist_len);
                for pass_k in 0..4u64 {
                    let (src, dst) = ((pass_k % 2) as usize, ((pass_k + 1) % 2) as usize);
                    self.radix_pass(
                        ctx,
                        &mut pass,
                        DEPTH_SORT + pass_k,
                        SCAN_DEPTH_HIST,
                        [&w.keys[src], &w.vals[src]],
                        [&w.keys[dst], &w.vals[dst]],
                        w,
                        Groups::Direct(n_blocks),
                        scan_groups.map(Groups::Direct),
                        add_sizes(hist_len).map(Groups::Direct),
                    );
                }
                // 3. Counts in depth order, their scan, the indirect sizes.
                self.dispatch(
                    ctx,
                    &mut pass,
                    &self.pipelines.gather_counts,
                    &[
                        (1, self.count.as_entire_binding()),
                        (2, w.counts.as_entire_binding()),
                        (3, w.vals[0].as_entire_binding()),
                        (4, w.offsets.as_entire_binding()),
                    ],
                    Groups::Direct(ceil_div(n, 256)),
                );
                self.scan(ctx, &mut pass, SCAN_COUNTS, &w.offsets, w, scan_sizes(n).map(Groups::Direct), add_sizes(n).map(Groups::Direct));
                self.dispatch(
                    ctx,
                    &mut pass,
                    &self.pipelines.make_args,
                    &[
                        (0, self.param(BIN)),
                        (1, self.count.as_entire_binding()),
                        (2, w.counts.as_entire_binding()),
                        (3, w.vals[0].as_entire_binding()),
                        (4, w.offsets.as_entire_binding()),
                        (9, self.args.as_entire_binding()),
                        (10, self.stats.as_entire_binding()),
                        (11, w.keys[0].as_entire_binding()),
                    ],
                    Groups::Direct(1),
                );
                // 4. The intersections, in depth order.
                self.dispatch(
                    ctx,
                    &mut pass,
                    &self.pipelines.emit,
                    &[
                        (0, self.param(BIN)),
                        (1, self.count.as_entire_binding()),
                        (2, w.counts.as_entire_binding()),
                        (3, w.vals[0].as_entire_binding()),
                        (4, w.offsets.as_entire_binding()),
                        (5, w.proj_u.as_entire_binding()),
                        (6, w.ikeys[0].as_entire_binding()),
                        (7, w.ivals[0].as_entire_binding()),
                    ],
                    Groups::Direct(ceil_div(n, 256)),
                );
                // 5. Stable sort by tile, then each tile's range.
                for pass_k in 0..u64::from(tile_passes) {
                    let (src, dst) = ((pass_k % 2) as usize, ((pass_k + 1) % 2) as usize);
                    self.radix_pass(
                        ctx,
                        &mut pass,
                        TILE_SORT + pass_k,
                        SCAN_TILE_HIST,
                        [&w.ikeys[src], &w.ivals[src]],
                        [&w.ikeys[dst], &w.ivals[dst]],
                        w,
                        Groups::Indirect(ARGS_SORT_BLOCKS),
                        ARGS_SCAN.map(Groups::Indirect),
                        ARGS_ADD.map(Groups::Indirect),
                    );
                }
                let sorted = (tile_passes % 2) as usize;
                self.dispatch(
                    ctx,
                    &mut pass,
                    &self.pipelines.tile_ranges,
                    &[(1, self.count.as_entire_binding()), (6, w.ikeys[sorted].as_entire_binding()), (8, w.ranges.as_entire_binding())],
                    Groups::Indirect(ARGS_TILES_M),
                );
                // 6. Composite, tile by tile.
                let bind = Self::bind(
                    ctx,
                    &self.pipelines.rasterise,
                    &[
                        (0, wgpu::BindingResource::Buffer(frame)),
                        (1, w.proj_f.as_entire_binding()),
                        (2, w.proj_u.as_entire_binding()),
                        (3, w.ivals[sorted].as_entire_binding()),
                        (4, w.ranges.as_entire_binding()),
                        (5, w.out_colour.as_entire_binding()),
                        (6, w.out_depth.as_entire_binding()),
                    ],
                );
                pass.set_pipeline(&self.pipelines.rasterise);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(tiles_x, vh.div_ceil(TILE), 1);
                drop(pass);
            }
            if let Some(f) = feedback {
                enc.copy_buffer_to_buffer(&self.stats, 0, f, 0, Some(16));
            }
            enc.finish()
        })
    }

    fn param(&self, slot: u64) -> wgpu::BindingResource<'_> {
        wgpu::BindingResource::Buffer(wgpu::BufferBinding { buffer: &self.params, offset: slot * PARAMS_SLOT, size: wgpu::BufferSize::new(32) })
    }

    fn bind(ctx: &GpuContext, pipeline: &wgpu::ComputePipeline, entries: &[(u32, wgpu::BindingResource<'_>)]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry<'_>> =
            entries.iter().map(|(binding, resource)| wgpu::BindGroupEntry { binding: *binding, resource: resource.clone() }).collect();
        ctx.device.create_bind_group(&wgpu::BindGroupDescriptor { label: None, layout: &pipeline.get_bind_group_layout(0), entries: &entries })
    }

    fn dispatch(
        &self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        pipeline: &wgpu::ComputePipeline,
        entries: &[(u32, wgpu::BindingResource<'_>)],
        groups: Groups,
    ) {
        let bind = Self::bind(ctx, pipeline, entries);
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &bind, &[]);
        match groups {
            Groups::Direct(0) => {}
            Groups::Direct(g) => {
                let (x, y) = grid(g);
                pass.dispatch_workgroups(x, y, 1);
            }
            Groups::Indirect(offset) => pass.dispatch_workgroups_indirect(&self.args, offset),
        }
    }

    /// One 8-bit pass of the stable radix sort: histogram, its scan, scatter.
    #[allow(clippy::too_many_arguments)]
    fn radix_pass(
        &self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        slot: u64,
        scan_slot: u64,
        src: [&wgpu::Buffer; 2],
        dst: [&wgpu::Buffer; 2],
        w: &Work,
        blocks: Groups,
        scan_groups: [Groups; 3],
        add_groups: [Groups; 2],
    ) {
        self.dispatch(
            ctx,
            pass,
            &self.pipelines.histogram,
            &[(0, self.param(slot)), (1, src[0].as_entire_binding()), (5, w.hist.as_entire_binding()), (6, self.count.as_entire_binding())],
            blocks,
        );
        self.scan(ctx, pass, scan_slot, &w.hist, w, scan_groups, add_groups);
        self.dispatch(
            ctx,
            pass,
            &self.pipelines.scatter,
            &[
                (0, self.param(slot)),
                (1, src[0].as_entire_binding()),
                (2, src[1].as_entire_binding()),
                (3, dst[0].as_entire_binding()),
                (4, dst[1].as_entire_binding()),
                (5, w.hist.as_entire_binding()),
                (6, self.count.as_entire_binding()),
            ],
            blocks,
        );
    }

    /// The exclusive scan of `data` in place: three levels of block scans, then the block sums
    /// added back down.
    fn scan(
        &self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        slot: u64,
        data: &wgpu::Buffer,
        w: &Work,
        scan_groups: [Groups; 3],
        add_groups: [Groups; 2],
    ) {
        let levels = [data, &w.sums[0], &w.sums[1], &w.sums[2]];
        for l in 0..3 {
            self.dispatch(
                ctx,
                pass,
                &self.pipelines.scan_blocks,
                &[
                    (0, self.param(slot + l as u64)),
                    (1, levels[l].as_entire_binding()),
                    (2, levels[l + 1].as_entire_binding()),
                    (3, self.count.as_entire_binding()),
                ],
                scan_groups[l],
            );
        }
        for l in [1usize, 0] {
            self.dispatch(
                ctx,
                pass,
                &self.pipelines.add_sums,
                &[
                    (0, self.param(slot + l as u64)),
                    (1, levels[l].as_entire_binding()),
                    (2, levels[l + 1].as_entire_binding()),
                    (3, self.count.as_entire_binding()),
                ],
                add_groups[1 - l],
            );
        }
    }

    fn read(&self, ctx: &GpuContext, g: &GpuGaussians, width: u32, height: u32, opts: &RenderOptions) -> Result<(RenderOutput, u32), GpuError> {
        let Some(w) = self.work.as_ref() else { return Err(GpuError::Readback("no work buffers".into())) };
        let pixels = u64::from(width) * u64::from(height);
        let (colour, depth, stats) =
            ctx.checked(|| (staging(ctx, "read colour", pixels * 16), staging(ctx, "read depth", pixels * 8), staging(ctx, "read stats", 16)))?;
        ctx.checked(|| {
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("gsnav read") });
            enc.copy_buffer_to_buffer(&w.out_colour, 0, &colour, 0, Some(pixels * 16));
            enc.copy_buffer_to_buffer(&w.out_depth, 0, &depth, 0, Some(pixels * 8));
            enc.copy_buffer_to_buffer(&self.stats, 0, &stats, 0, Some(16));
            ctx.queue.submit([enc.finish()]);
        })?;
        let bytes = read_buffers(ctx, &[&colour, &depth, &stats])?;
        let c: &[f32] = bytemuck::cast_slice(&bytes[0]);
        let d: &[f32] = bytemuck::cast_slice(&bytes[1]);
        let s: &[u32] = bytemuck::cast_slice(&bytes[2]);
        let n = pixels as usize;
        let mut out = RenderOutput::empty(width, height, opts);
        for p in 0..n {
            out.colour[p] = [c[4 * p], c[4 * p + 1], c[4 * p + 2]];
            out.opacity[p] = c[4 * p + 3];
            out.depth_acc[p] = d[2 * p];
            out.depth_expected[p] = d[2 * p + 1];
        }
        // Visible splats are the last view's; intersections are summed over the views, and the
        // largest view's count sizes the buffers.
        let (visible, needed, intersections) = (s[1], s[2], s[3]);
        if needed == u32::MAX {
            return Err(GpuError::TooLarge {
                what: "the tile intersections (more than 2^32)",
                needed_bytes: u64::from(u32::MAX) * 4,
                limit_bytes: u64::from(Self::max_cap(ctx)) * 4,
            });
        }
        out.stats = RenderStats { splats_total: g.len(), splats_visible: visible as usize, intersections: intersections as usize, contributions: 0 };
        Ok((out, needed))
    }
}

/// Group counts of a three-level scan of `len` entries.
fn scan_sizes(len: u32) -> [u32; 3] {
    let l1 = ceil_div(len, SCAN_BLOCK);
    let l2 = ceil_div(l1, SCAN_BLOCK);
    [ceil_div(len, SCAN_BLOCK), ceil_div(l1, SCAN_BLOCK), ceil_div(l2, SCAN_BLOCK)]
}

/// Group counts of adding back levels 1 and 0.
fn add_sizes(len: u32) -> [u32; 2] {
    let l1 = ceil_div(len, SCAN_BLOCK);
    [ceil_div(l1, 256), ceil_div(len, 256)]
}

/// The views of a camera with the output's width and height.
pub(crate) fn views_of(camera: &Camera) -> Result<(Vec<View>, u32, u32), GpuError> {
    let out = match camera {
        Camera::Pinhole(c) => {
            c.intrinsics.validate().map_err(crate::raster::RenderError::from)?;
            (vec![View::Pinhole(*c)], c.intrinsics.width, c.intrinsics.height)
        }
        Camera::Orthographic(o) => (vec![View::Orthographic(*o)], o.width, o.height),
        Camera::Panorama(p) => (p.views().into_iter().map(View::Pinhole).collect(), p.width(), p.height()),
    };
    // Footprints are packed as 16-bit pixel coordinates.
    if out.1 >= 1 << 16 || out.2 >= 1 << 16 {
        return Err(GpuError::Unsupported("images 65,536 pixels or more wide or high"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::GpuLimits;

    /// Sorts (key, value) pairs on the device with the renderer's radix passes and scan.
    fn gpu_sort(ctx: &GpuContext, r: &mut ComputeRenderer, keys: &[u32], passes: u64) -> (Vec<u32>, Vec<u32>) {
        let n = keys.len() as u32;
        r.ensure_work(ctx, n, 1, 1).unwrap();
        let w = r.work.as_ref().unwrap();
        let vals: Vec<u32> = (0..n).collect();
        ctx.queue.write_buffer(&w.keys[0], 0, bytemuck::cast_slice(keys));
        ctx.queue.write_buffer(&w.vals[0], 0, bytemuck::cast_slice(&vals));
        ctx.queue.write_buffer(&r.count, 0, bytemuck::cast_slice(&[n, 0u32, 0, 0]));
        let mut params = vec![0u8; (SLOTS * PARAMS_SLOT) as usize];
        for k in 0..4u64 {
            let p = PassParams { shift: k as u32 * 8, ..PassParams::default() };
            params[(k * PARAMS_SLOT) as usize..][..32].copy_from_slice(bytemuck::bytes_of(&p));
        }
        for l in 0..3u64 {
            let p = PassParams { mode: 1, level: l as u32, ..PassParams::default() };
            params[((SCAN_DEPTH_HIST + l) * PARAMS_SLOT) as usize..][..32].copy_from_slice(bytemuck::bytes_of(&p));
        }
        ctx.queue.write_buffer(&r.params, 0, &params);
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
            let hist_len = 256 * ceil_div(n, SORT_BLOCK);
            for k in 0..passes {
                let (src, dst) = ((k % 2) as usize, ((k + 1) % 2) as usize);
                r.radix_pass(
                    ctx,
                    &mut pass,
                    DEPTH_SORT + k,
                    SCAN_DEPTH_HIST,
                    [&w.keys[src], &w.vals[src]],
                    [&w.keys[dst], &w.vals[dst]],
                    w,
                    Groups::Direct(ceil_div(n, SORT_BLOCK)),
                    scan_sizes(hist_len).map(Groups::Direct),
                    add_sizes(hist_len).map(Groups::Direct),
                );
            }
        }
        let out = (passes % 2) as usize;
        let sk = staging(ctx, "k", u64::from(n) * 4);
        let sv = staging(ctx, "v", u64::from(n) * 4);
        enc.copy_buffer_to_buffer(&w.keys[out], 0, &sk, 0, Some(u64::from(n) * 4));
        enc.copy_buffer_to_buffer(&w.vals[out], 0, &sv, 0, Some(u64::from(n) * 4));
        ctx.queue.submit([enc.finish()]);
        let b = read_buffers(ctx, &[&sk, &sv]).unwrap();
        (bytemuck::cast_slice(&b[0]).to_vec(), bytemuck::cast_slice(&b[1]).to_vec())
    }

    /// The radix sort is a stable sort: against the standard library's, on sizes around the
    /// block and scan-block edges and on keys with many ties.
    #[test]
    fn radix_sort_is_stable_and_sorted() {
        let Ok(ctx) = GpuContext::new(GpuLimits::WebGpuDefault) else {
            assert!(std::env::var_os("CI").is_none(), "no GPU adapter in CI");
            return;
        };
        let mut r = ComputeRenderer::new(&ctx).unwrap();
        let mut state = 12345u64;
        let mut next = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 33) as u32
        };
        for (n, modulo, passes) in [(1u32, u32::MAX, 4u64), (1000, 7, 1), (1024, 1000, 2), (5000, u32::MAX, 4), (140_000, 300, 2), (600_000, u32::MAX, 4)] {
            let keys: Vec<u32> = (0..n).map(|_| if modulo == u32::MAX { next() } else { next() % modulo }).collect();
            let mask = if passes >= 4 { u32::MAX } else { (1u32 << (8 * passes)) - 1 };
            let mut expected: Vec<(u32, u32)> = keys.iter().enumerate().map(|(i, &k)| (k & mask, i as u32)).collect();
            expected.sort_by_key(|&(k, _)| k);
            let (k, v) = gpu_sort(&ctx, &mut r, &keys, passes);
            let got: Vec<(u32, u32)> = k.iter().map(|k| k & mask).zip(v).collect();
            assert_eq!(got, expected, "n {n}, modulo {modulo}, passes {passes}");
        }
    }
}
