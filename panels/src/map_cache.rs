//! The Gaussian map at a step, rebuilt from the store's per-step deltas (`MapUpdated`), with
//! checkpoints so that stepping back does not replay the whole episode. Pure computation: a
//! recording and a live episode fill the same store.

use crate::store::EpisodeStore;
use gsnav_core::navigator::NavEvent;
use gsnav_renderer::GaussianSet;
use std::collections::BTreeMap;
use std::sync::Arc;

/// Steps between checkpoints (a 40k-splat map is about 2.5 MB).
const CHECKPOINT_EVERY: u32 = 50;

/// The map after the deltas up to some step, and checkpoints along the way. Each is keyed by
/// the last step whose delta it holds, so a live episode's delta that arrives after its step
/// was first shown is applied at the next call.
#[derive(Debug, Default)]
pub struct MapCache {
    current: Option<(u32, Arc<GaussianSet>)>,
    checkpoints: BTreeMap<u32, Arc<GaussianSet>>,
}

impl MapCache {
    /// The map after step `step`'s update (the latest one at or before it); `None` before the
    /// first update. A delta that does not fit the map before it is an error naming its step.
    pub fn map_at(&mut self, store: &EpisodeStore, step: u32) -> Result<Option<Arc<GaussianSet>>, String> {
        let from_current = self.current.as_ref().filter(|(s, _)| *s <= step).cloned();
        let from_checkpoint = self.checkpoints.range(..=step).next_back().map(|(s, m)| (*s, m.clone()));
        let base = match (from_current, from_checkpoint) {
            (Some(a), Some(b)) => Some(if a.0 >= b.0 { a } else { b }),
            (a, b) => a.or(b),
        };
        let (mut applied, mut map) = match base {
            Some((s, m)) => (s, Some(m)),
            None => (0, None),
        };
        let steps: Vec<u32> = if applied < step { store.timeline().steps.range(applied + 1..=step).copied().collect() } else { Vec::new() };
        for s in steps {
            for e in store.events_at(s) {
                if let NavEvent::MapUpdated { delta, .. } = e {
                    let mut m = map.take().map_or_else(|| GaussianSet::with_sh_degree(delta.appended.sh_degree), Arc::unwrap_or_clone);
                    delta.apply(&mut m).map_err(|e| format!("the map delta of step {s}: {e}"))?;
                    let m = Arc::new(m);
                    applied = s;
                    if s % CHECKPOINT_EVERY == 0 {
                        self.checkpoints.insert(s, m.clone());
                    }
                    map = Some(m);
                }
            }
        }
        if let Some(m) = &map {
            self.current = Some((applied, m.clone()));
        }
        Ok(map)
    }

    /// Forgets everything (a new store).
    pub fn clear(&mut self) {
        *self = Self::default();
    }
}
