//! The gsnav commands and the viewer, as a library: the binary (`main.rs`) parses the command
//! line and calls them; the end-to-end tests (`tests/`) drive the viewer through it.

// The commands' helpers became public with the library; `#[must_use]` on each says nothing here.
#![allow(clippy::must_use_candidate)]

pub mod bench;
pub mod bench_episode;
#[cfg(feature = "gpu")]
pub mod bench_gpu;
pub mod bench_grad;
pub mod bench_perception;
pub mod bench_recordings;
pub mod bench_replay;
#[cfg(feature = "gpu")]
pub mod bench_viewer;
pub mod bench_web;
pub mod config;
pub mod episode;
pub mod eval_cmd;
pub mod eval_compare;
pub mod export_cmd;
pub mod fidelity;
pub mod gpu_cli;
pub mod http;
pub mod info_cmd;
pub mod io;
pub mod live;
pub mod malloc;
pub mod map_cmd;
pub mod render_cmd;
pub mod replay_cmd;
pub mod run_cmd;
pub mod serve_cmd;
pub mod serve_web;
pub mod sim_cli;
pub mod sim_stats;
pub mod view;
