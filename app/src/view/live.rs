//! The viewer's live episode: the navigator runs on a worker thread (the same setup and loop
//! as `gsnav run`) and streams every event to the viewer; the viewer pauses, steps, resumes or
//! stops it between steps.

use crate::episode::run_episode_while;
use gsnav_core::navigator::NavEvent;
use gsnav_panels::Reply;
use gsnav_panels::requests::LiveCommand;
use std::sync::mpsc::Sender;
use std::sync::{Arc, Condvar, Mutex, PoisonError};

/// The live episode to run (the `gsnav view` flags without a file): `gsnav run`'s episode
/// flags, and whether it starts paused.
#[derive(Clone, Debug, clap::Args)]
pub struct LiveArgs {
    #[command(flatten)]
    pub episode: crate::run_cmd::EpisodeArgs,
    /// Start with the navigator paused (step it from the timeline).
    #[arg(long)]
    pub paused: bool,
}

#[derive(Debug, Default)]
struct Flags {
    paused: bool,
    /// Steps allowed while paused.
    steps: u32,
    stop: bool,
}

/// The handle the viewer keeps: commands go in, the worker waits on them between steps.
#[derive(Debug, Clone)]
pub struct LiveHandle {
    flags: Arc<(Mutex<Flags>, Condvar)>,
    replies: Sender<Reply>,
}

impl LiveHandle {
    pub fn command(&self, c: LiveCommand) {
        let (lock, cv) = &*self.flags;
        let mut f = lock.lock().unwrap_or_else(PoisonError::into_inner);
        match c {
            LiveCommand::Pause => f.paused = true,
            LiveCommand::Resume => {
                f.paused = false;
                f.steps = 0;
            }
            LiveCommand::Step => {
                f.paused = true;
                f.steps += 1;
            }
            LiveCommand::Stop => f.stop = true,
        }
        let _ = self.replies.send(Reply::LivePaused(f.paused));
        cv.notify_all();
    }
}

/// The setup of the live episode as the recording's meta would name it.
pub fn meta_lines(args: &LiveArgs) -> Vec<(String, String)> {
    vec![
        ("house".into(), args.episode.house.to_string()),
        ("target".into(), args.episode.target.clone()),
        ("planner".into(), format!("{:?}", args.episode.nav.planner).to_lowercase()),
        ("detector".into(), "semantic".into()),
    ]
}

/// Starts the live episode; its events and its end come back as replies (`wake` asks the UI
/// for a frame).
pub fn start(args: LiveArgs, replies: Sender<Reply>, wake: impl Fn() + Send + 'static) -> LiveHandle {
    let handle = LiveHandle { flags: Arc::new((Mutex::new(Flags { paused: args.paused, ..Flags::default() }), Condvar::new())), replies: replies.clone() };
    let flags = handle.flags.clone();
    let _ = replies.send(Reply::LiveStarted { name: format!("live: house {}, {}", args.episode.house, args.episode.target), meta: meta_lines(&args) });
    let _ = replies.send(Reply::LivePaused(args.paused));
    std::thread::Builder::new()
        .name("gsnav-live".into())
        .spawn(move || {
            let result = run(&args, &replies, &flags, &wake).map_err(|e| gsnav_core::redact::redact_urls(&format!("{e:#}")));
            let _ = replies.send(Reply::LiveEnded(result));
            wake();
        })
        .map_or_else(
            |e| {
                let _ = handle.replies.send(Reply::LiveEnded(Err(format!("cannot start the navigator thread: {e}"))));
            },
            |_| {},
        );
    handle
}

fn run(live: &LiveArgs, replies: &Sender<Reply>, flags: &Arc<(Mutex<Flags>, Condvar)>, wake: &dyn Fn()) -> anyhow::Result<String> {
    let args = &live.episode;
    let (w, h) = crate::eval_cmd::parse_size(&args.size)?;
    let (config, agent) = args.nav.navigator_config()?;
    let sensor = gsnav_sim::SensorConfig { width: w, height: h, ..gsnav_sim::SensorConfig::default() };
    let (_, target, planner_seed, scene, mut env, goals, episode) = crate::run_cmd::episode_setup(args, None, agent, sensor)?;
    let categories: std::collections::HashMap<u32, String> = scene.instances.iter().map(|i| (i.id, i.category.clone())).collect();
    args.nav.check_endpoints()?;
    let nav = args.nav.navigator(config, &target, planner_seed, &categories, Some((&env.grid, &goals)))?.keeping_observations(true);
    let mut sink = |e: &NavEvent| {
        let _ = replies.send(Reply::Event(Box::new(e.clone())));
        wake();
    };
    let mut stopped_at = None;
    let run = run_episode_while(&mut env, &goals, &episode, nav, args.max_steps, args.nav.allow_fallback, &mut sink, |_, steps| {
        let (lock, cv) = &**flags;
        let mut f = lock.lock().unwrap_or_else(PoisonError::into_inner);
        loop {
            if f.stop {
                stopped_at = Some(steps);
                return false;
            }
            if !f.paused {
                return true;
            }
            if f.steps > 0 {
                f.steps -= 1;
                return true;
            }
            f = cv.wait(f).unwrap_or_else(PoisonError::into_inner);
        }
    })?;
    if let Some(s) = stopped_at {
        return Ok(format!("stopped by the user after {s} steps (not a result: the agent did not call STOP)"));
    }
    let r = &run.result;
    Ok(format!("success {} · SPL {:.3} · {} steps · distance to goal {:.2} m", r.success, r.spl, r.steps, r.distance_to_goal_m))
}
