//! The time model (after Rerun): one timeline of steps. Widgets and shortcuts never set the
//! step; they push [`TimeCommand`]s, and [`TimeControl::apply`] applies them once per frame,
//! then advances a playing timeline. Stepping moves to the next step that has data.

use crate::store::Timeline;

/// What a widget or a shortcut asks of the timeline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeCommand {
    Play,
    Pause,
    TogglePlay,
    /// The next step with data (pauses playback).
    StepForward,
    /// The previous step with data (pauses playback).
    StepBack,
    NextPlanning,
    PrevPlanning,
    NextVerification,
    PrevVerification,
    First,
    Last,
    /// The step with data at or before this one.
    Seek(u32),
    /// Playback speed in steps per second, clamped to [`MIN_SPEED`, `MAX_SPEED`].
    SetSpeed(f32),
    Faster,
    Slower,
}

pub const MIN_SPEED: f32 = 0.25;
pub const MAX_SPEED: f32 = 64.0;

/// The current step, whether it plays, and how fast.
#[derive(Clone, Debug)]
pub struct TimeControl {
    step: u32,
    playing: bool,
    speed_steps_per_s: f32,
    /// Fractional steps played but not yet taken.
    carry_steps: f32,
    /// A live episode: playing at the last step waits for new steps instead of stopping.
    live: bool,
    pending: Vec<TimeCommand>,
}

impl Default for TimeControl {
    fn default() -> Self {
        Self { step: 0, playing: false, speed_steps_per_s: 4.0, carry_steps: 0.0, live: false, pending: Vec::new() }
    }
}

impl TimeControl {
    /// Queues a command for the next [`Self::apply`].
    pub fn push(&mut self, command: TimeCommand) {
        self.pending.push(command);
    }

    #[must_use]
    pub fn step(&self) -> u32 {
        self.step
    }

    #[must_use]
    pub fn playing(&self) -> bool {
        self.playing
    }

    #[must_use]
    pub fn speed_steps_per_s(&self) -> f32 {
        self.speed_steps_per_s
    }

    /// Follows a live episode: playback at the last step waits for the steps to come.
    pub fn set_live(&mut self, live: bool) {
        self.live = live;
    }

    /// Applies the queued commands in order, then advances a playing timeline by `dt_s`
    /// seconds. True when the step changed.
    pub fn apply(&mut self, timeline: &Timeline, dt_s: f32) -> bool {
        let before = self.step;
        // A step without data (the initial 0, a seek between steps) snaps to one with data.
        if !timeline.steps.contains(&self.step)
            && let Some(s) = timeline.at_or_before(self.step)
        {
            self.step = s;
        }
        for command in std::mem::take(&mut self.pending) {
            self.command(timeline, command);
        }
        if self.playing {
            self.advance(timeline, dt_s);
        }
        self.step != before
    }

    fn command(&mut self, timeline: &Timeline, command: TimeCommand) {
        let first_after = |set: &std::collections::BTreeSet<u32>, s: u32| set.range(s.saturating_add(1)..).next().copied();
        let last_before = |set: &std::collections::BTreeSet<u32>, s: u32| set.range(..s).next_back().copied();
        match command {
            TimeCommand::Play => self.play(timeline),
            TimeCommand::Pause => self.playing = false,
            TimeCommand::TogglePlay => {
                if self.playing {
                    self.playing = false;
                } else {
                    self.play(timeline);
                }
            }
            TimeCommand::StepForward => self.jump(timeline.next(self.step)),
            TimeCommand::StepBack => self.jump(timeline.prev(self.step)),
            TimeCommand::NextPlanning => self.jump(first_after(&timeline.planning, self.step)),
            TimeCommand::PrevPlanning => self.jump(last_before(&timeline.planning, self.step)),
            TimeCommand::NextVerification => self.jump(first_after(&timeline.verification, self.step)),
            TimeCommand::PrevVerification => self.jump(last_before(&timeline.verification, self.step)),
            TimeCommand::First => self.jump(timeline.first()),
            TimeCommand::Last => self.jump(timeline.last()),
            TimeCommand::Seek(s) => self.jump(timeline.at_or_before(s)),
            TimeCommand::SetSpeed(v) => {
                if v.is_finite() {
                    self.speed_steps_per_s = v.clamp(MIN_SPEED, MAX_SPEED);
                }
            }
            TimeCommand::Faster => self.speed_steps_per_s = (self.speed_steps_per_s * 2.0).min(MAX_SPEED),
            TimeCommand::Slower => self.speed_steps_per_s = (self.speed_steps_per_s / 2.0).max(MIN_SPEED),
        }
    }

    /// Moves to `to` (where there is such a step) and pauses, as a step or a jump does.
    fn jump(&mut self, to: Option<u32>) {
        if let Some(s) = to {
            self.step = s;
        }
        self.playing = false;
        self.carry_steps = 0.0;
    }

    /// Plays from here, or from the first step when a finished recording is at its end.
    fn play(&mut self, timeline: &Timeline) {
        if !self.live && timeline.last() == Some(self.step) {
            self.step = timeline.first().unwrap_or(self.step);
        }
        self.playing = true;
        self.carry_steps = 0.0;
    }

    fn advance(&mut self, timeline: &Timeline, dt_s: f32) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        self.carry_steps += dt_s * self.speed_steps_per_s;
        while self.carry_steps >= 1.0 {
            let Some(s) = timeline.next(self.step) else {
                // The end: a recording stops, a live episode waits for more.
                self.carry_steps = 0.0;
                self.playing = self.live;
                break;
            };
            self.step = s;
            self.carry_steps -= 1.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timeline() -> Timeline {
        Timeline { steps: [1, 2, 3, 5, 8, 9, 12].into(), planning: [3, 9].into(), verification: [8].into() }
    }

    fn applied(t: &mut TimeControl, tl: &Timeline, commands: &[TimeCommand]) -> u32 {
        for c in commands {
            t.push(*c);
        }
        t.apply(tl, 0.0);
        t.step()
    }

    #[test]
    fn steps_move_between_steps_with_data() {
        let tl = timeline();
        let mut t = TimeControl::default();
        assert_eq!(applied(&mut t, &tl, &[]), 1, "the initial step snaps to the first with data");
        assert_eq!(applied(&mut t, &tl, &[TimeCommand::StepForward, TimeCommand::StepForward, TimeCommand::StepForward]), 5);
        assert_eq!(applied(&mut t, &tl, &[TimeCommand::StepBack]), 3);
        assert_eq!(applied(&mut t, &tl, &[TimeCommand::NextPlanning]), 9);
        assert_eq!(applied(&mut t, &tl, &[TimeCommand::NextPlanning]), 9, "no later planning step: stay");
        assert_eq!(applied(&mut t, &tl, &[TimeCommand::PrevVerification]), 8);
        assert_eq!(applied(&mut t, &tl, &[TimeCommand::PrevPlanning]), 3);
        assert_eq!(applied(&mut t, &tl, &[TimeCommand::Seek(7)]), 5, "a seek between steps lands on the one before");
        assert_eq!(applied(&mut t, &tl, &[TimeCommand::Seek(0)]), 1);
        assert_eq!(applied(&mut t, &tl, &[TimeCommand::Last]), 12);
        assert_eq!(applied(&mut t, &tl, &[TimeCommand::StepForward]), 12);
        assert_eq!(applied(&mut t, &tl, &[TimeCommand::First, TimeCommand::NextVerification]), 8, "commands apply in order");
    }

    #[test]
    fn playback_advances_at_its_speed_and_stops_at_the_end() {
        let tl = timeline();
        let mut t = TimeControl::default();
        assert!(t.apply(&tl, 0.0), "the initial step snaps to step 1");
        t.push(TimeCommand::SetSpeed(2.0));
        t.push(TimeCommand::Play);
        assert!(!t.apply(&tl, 0.4), "0.8 steps: not yet");
        assert!(t.apply(&tl, 0.1));
        assert_eq!(t.step(), 2);
        t.apply(&tl, 1.0);
        assert_eq!(t.step(), 5);
        t.apply(&tl, 100.0);
        assert_eq!((t.step(), t.playing()), (12, false), "a recording stops at its end");
        t.push(TimeCommand::Play);
        t.apply(&tl, 0.0);
        assert_eq!((t.step(), t.playing()), (1, true), "play at the end starts over");
        t.push(TimeCommand::StepForward);
        t.apply(&tl, 10.0);
        assert_eq!((t.step(), t.playing()), (2, false), "stepping pauses");
        for _ in 0..20 {
            t.push(TimeCommand::Faster);
        }
        t.push(TimeCommand::SetSpeed(f32::NAN));
        t.apply(&tl, 0.0);
        assert_eq!(t.speed_steps_per_s(), MAX_SPEED);
    }

    #[test]
    fn a_live_episode_waits_at_its_end_for_new_steps() {
        let mut tl = timeline();
        let mut t = TimeControl::default();
        t.set_live(true);
        t.push(TimeCommand::Last);
        t.push(TimeCommand::Play);
        t.apply(&tl, 0.0);
        t.apply(&tl, 5.0);
        assert_eq!((t.step(), t.playing()), (12, true));
        tl.steps.insert(13);
        t.apply(&tl, 0.3);
        assert_eq!(t.step(), 13, "the new step plays as it arrives");
    }
}
