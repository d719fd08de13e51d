//! An episode's navigator events by step. A recording fills it once; a live episode appends
//! to it as the navigator's sink receives events. Either way the panels read the same store.

use gsnav_core::navigator::NavEvent;
use std::collections::{BTreeMap, BTreeSet};

/// The steps that hold data, and those with a planning step or a verification.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Timeline {
    pub steps: BTreeSet<u32>,
    pub planning: BTreeSet<u32>,
    pub verification: BTreeSet<u32>,
}

impl Timeline {
    /// The first step with data after `step`.
    #[must_use]
    pub fn next(&self, step: u32) -> Option<u32> {
        self.steps.range(step.saturating_add(1)..).next().copied()
    }

    /// The last step with data before `step`.
    #[must_use]
    pub fn prev(&self, step: u32) -> Option<u32> {
        self.steps.range(..step).next_back().copied()
    }

    #[must_use]
    pub fn first(&self) -> Option<u32> {
        self.steps.first().copied()
    }

    #[must_use]
    pub fn last(&self) -> Option<u32> {
        self.steps.last().copied()
    }

    /// The step with data nearest to `step` at or before it (else the first one).
    #[must_use]
    pub fn at_or_before(&self, step: u32) -> Option<u32> {
        self.steps.range(..=step).next_back().copied().or_else(|| self.first())
    }
}

/// Events by step, in the order they came.
#[derive(Clone, Debug, Default)]
pub struct EpisodeStore {
    events: BTreeMap<u32, Vec<NavEvent>>,
    timeline: Timeline,
}

impl EpisodeStore {
    /// A store holding `events` (a recording's, in any order of steps).
    #[must_use]
    pub fn from_events(events: impl IntoIterator<Item = NavEvent>) -> Self {
        let mut store = Self::default();
        for e in events {
            store.append(e);
        }
        store
    }

    /// Adds one event (a live episode's sink calls this as events happen).
    pub fn append(&mut self, event: NavEvent) {
        let step = event.step();
        self.timeline.steps.insert(step);
        match &event {
            NavEvent::PlanningInputs { .. } | NavEvent::Planned { .. } => {
                self.timeline.planning.insert(step);
            }
            NavEvent::Verified { .. } => {
                self.timeline.verification.insert(step);
            }
            _ => {}
        }
        self.events.entry(step).or_default().push(event);
    }

    /// The events of `step` (empty where it has none).
    #[must_use]
    pub fn events_at(&self, step: u32) -> &[NavEvent] {
        self.events.get(&step).map_or(&[], Vec::as_slice)
    }

    /// The latest event at or before `step` that `pick` accepts (the map, metrics or answer
    /// in force at a step that has none of its own).
    pub fn latest<'a, T>(&'a self, step: u32, mut pick: impl FnMut(&'a NavEvent) -> Option<T>) -> Option<T> {
        self.events.range(..=step).rev().find_map(|(_, evs)| evs.iter().rev().find_map(&mut pick))
    }

    #[must_use]
    pub fn timeline(&self) -> &Timeline {
        &self.timeline
    }

    /// Events held, over all steps.
    #[must_use]
    pub fn len(&self) -> usize {
        self.events.values().map(Vec::len).sum()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.events.is_empty()
    }
}
