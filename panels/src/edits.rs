//! The user's edits of one planning step, as the panels hold them, and the answers they got
//! back. Turned into the replay service's [`ReplayEdits`] for each re-render.

use crate::requests::{JobId, PlannerChoice, Slot};
use gsnav_core::annotate::AnnotationConfig;
use gsnav_core::navigator::seam::PromptText;
use gsnav_core::replay::{GazeEdit, ReplayEdits, ReplayOutput, TimedAnswer};
use gsnav_core::viewpoint::ViewpointMode;
use gsnav_renderer::image::Rgb8;
use std::collections::BTreeMap;
use std::sync::Arc;

/// The unobserved colours offered (the paper's purple first).
pub const UNOBSERVED_COLOURS: [(&str, Option<Rgb8>); 5] =
    [("purple", Some([128, 0, 128])), ("black", Some([0, 0, 0])), ("gray", Some([128, 128, 128])), ("white", Some([255, 255, 255])), ("none", None)];

/// The edits of the planning step at `step`, and what the replay and the planners made of them.
#[derive(Debug, Default)]
pub struct StepEdits {
    pub step: u32,
    /// The prompt template as edited (starts as the step's own).
    pub prompt: Option<PromptText>,
    /// The recorded template, to tell whether the text was edited.
    pub recorded_prompt: Option<PromptText>,
    pub gaze_px: BTreeMap<usize, (f32, f32)>,
    pub modes: BTreeMap<usize, ViewpointMode>,
    pub unobserved: Option<Option<Rgb8>>,
    pub annotation: Option<AnnotationConfig>,
    /// The replay of the current edits, and the edits it was made from.
    pub replay: Option<(ReplayEdits, Arc<ReplayOutput>)>,
    pub replay_job: Option<JobId>,
    pub replay_error: Option<String>,
    pub answers: BTreeMap<Slot, (String, Result<TimedAnswer, String>)>,
    pub answer_jobs: BTreeMap<Slot, JobId>,
    /// Slots to ask once the replay being made arrives.
    pub pending_asks: Vec<Slot>,
}

impl StepEdits {
    #[must_use]
    pub fn new(step: u32, recorded_prompt: Option<PromptText>) -> Self {
        Self { step, prompt: recorded_prompt.clone(), recorded_prompt, ..Self::default() }
    }

    /// The replay service's edits.
    #[must_use]
    pub fn replay_edits(&self) -> ReplayEdits {
        let mut e = ReplayEdits::default();
        for (&f, &(u, v)) in &self.gaze_px {
            e.frontiers.entry(f).or_default().gaze = Some(GazeEdit::Pixel { u, v });
        }
        for (&f, &m) in &self.modes {
            e.frontiers.entry(f).or_default().mode = Some(m);
        }
        e.unobserved_colour = self.unobserved;
        e.annotation.clone_from(&self.annotation);
        if self.prompt != self.recorded_prompt {
            e.prompt.clone_from(&self.prompt);
        }
        e
    }

    /// The replay, when it was made from the current edits.
    #[must_use]
    pub fn current_replay(&self) -> Option<&Arc<ReplayOutput>> {
        let edits = self.replay_edits();
        self.replay.as_ref().filter(|(e, _)| *e == edits).map(|(_, o)| o)
    }
}

/// The two planner configurations the prompt panel asks.
#[derive(Debug, Clone)]
pub struct PlannerSlots {
    pub a: PlannerChoice,
    pub b: PlannerChoice,
}

impl Default for PlannerSlots {
    fn default() -> Self {
        Self { a: PlannerChoice::Prior, b: PlannerChoice::Nearest }
    }
}
