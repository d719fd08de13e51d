//! The `replay` planner: answers taken, in order, from a recording of an earlier run (JSON
//! lines written by `gsnav run --record-answers`, one [`RecordedAnswer`] per planning step).
//! With the same seed, map and configuration the navigator asks the same questions, so a VLM
//! run can be repeated offline, without the endpoint, and stepped through in the viewer.

use super::{Planner, PlannerAnswer, PlannerError, PlanningQuery};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One planning step as recorded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordedAnswer {
    /// The navigator step it was given at.
    pub step: u32,
    /// The frontier ids offered then.
    pub frontier_ids: Vec<usize>,
    pub answer: PlannerAnswer,
}

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("cannot read the answer recording {path}: {message}")]
    Read { path: String, message: String },
    #[error("{path}:{line}: not a recorded answer: {message}")]
    Parse { path: String, line: usize, message: String },
    #[error("the answer recording {path} holds no answers")]
    Empty { path: String },
}

/// Replays recorded answers.
#[derive(Clone, Debug)]
pub struct ReplayPlanner {
    answers: Vec<RecordedAnswer>,
    next: usize,
}

impl ReplayPlanner {
    #[must_use]
    pub fn new(answers: Vec<RecordedAnswer>) -> Self {
        Self { answers, next: 0 }
    }

    /// Reads JSON lines (blank lines are skipped).
    pub fn load(path: &Path) -> Result<Self, ReplayError> {
        let text = std::fs::read_to_string(path).map_err(|e| ReplayError::Read { path: path.display().to_string(), message: e.to_string() })?;
        let mut answers = Vec::new();
        for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            answers.push(serde_json::from_str(line).map_err(|e| ReplayError::Parse {
                path: path.display().to_string(),
                line: i + 1,
                message: e.to_string(),
            })?);
        }
        if answers.is_empty() {
            return Err(ReplayError::Empty { path: path.display().to_string() });
        }
        Ok(Self::new(answers))
    }

    /// Answers not yet replayed.
    #[must_use]
    pub fn remaining(&self) -> usize {
        self.answers.len() - self.next
    }
}

impl Planner for ReplayPlanner {
    fn name(&self) -> String {
        "replay".into()
    }

    fn choose(&mut self, query: &PlanningQuery) -> Result<PlannerAnswer, PlannerError> {
        let Some(rec) = self.answers.get(self.next) else {
            return Err(PlannerError::ReplayExhausted { index: self.next + 1, held: self.answers.len() });
        };
        // The same frontiers must be on offer: ids are small integers, so another episode's
        // recording (or a run that went another way) would otherwise replay as if it fitted.
        if rec.frontier_ids != query.frontier_ids {
            return Err(PlannerError::ReplayDiverged {
                index: self.next + 1,
                recorded_step: rec.step,
                recorded: rec.frontier_ids.clone(),
                offered: query.frontier_ids.clone(),
            });
        }
        self.next += 1;
        let mut answer = rec.answer.clone();
        if let Some(chosen) = answer.chosen_frontier
            && !query.frontier_ids.contains(&chosen)
        {
            // The run has diverged from the recording: never trust an id not offered now.
            return Err(PlannerError::FrontierOutOfRange { chosen: chosen as i64, offered: query.frontier_ids.clone() });
        }
        answer.planner = format!("replay of {}", rec.answer.planner);
        Ok(answer)
    }

    fn wants_images(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn rec(step: u32, ids: Vec<usize>, chosen: usize) -> RecordedAnswer {
        RecordedAnswer {
            step,
            frontier_ids: ids,
            answer: PlannerAnswer {
                per_frontier: Vec::new(),
                reasoning: "r".into(),
                chosen_frontier: Some(chosen),
                confidence: Some(0.5),
                raw_text: "{}".into(),
                planner: "vlm:x".into(),
                usage: None,
            },
        }
    }

    fn query(ids: Vec<usize>) -> PlanningQuery {
        PlanningQuery { target_category: "chair".into(), frontier_ids: ids, images: Vec::new(), prompt: String::new(), frontiers: Vec::new() }
    }

    #[test]
    fn replays_in_order_and_refuses_divergence() {
        let dir = std::env::temp_dir().join(format!("gsnav-replay-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("answers.jsonl");
        let lines: Vec<String> =
            [rec(3, vec![1, 2], 2), rec(9, vec![1, 2, 3], 3), rec(20, vec![1], 1)].iter().map(|r| serde_json::to_string(r).unwrap()).collect();
        std::fs::write(&path, lines.join("\n\n")).unwrap();
        let mut p = ReplayPlanner::load(&path).unwrap();
        assert_eq!(p.remaining(), 3);
        assert_eq!(p.choose(&query(vec![1, 2])).unwrap().chosen_frontier, Some(2));
        let a = p.choose(&query(vec![1, 2, 3])).unwrap();
        assert_eq!((a.chosen_frontier, a.planner.as_str()), (Some(3), "replay of vlm:x"));
        // Another set of frontiers than recorded: the run diverged (not replayed as if it fitted).
        assert!(matches!(p.choose(&query(vec![4, 5])), Err(PlannerError::ReplayDiverged { index: 3, recorded_step: 20, .. })));
        assert_eq!(p.choose(&query(vec![1])).unwrap().chosen_frontier, Some(1));
        assert!(matches!(p.choose(&query(vec![1])), Err(PlannerError::ReplayExhausted { index: 4, held: 3 })));
        // A recorded choice that is not among the (same) offered ids is refused too.
        let mut bad = ReplayPlanner::new(vec![rec(1, vec![1, 2], 7)]);
        assert!(matches!(bad.choose(&query(vec![1, 2])), Err(PlannerError::FrontierOutOfRange { chosen: 7, .. })));
        std::fs::write(&path, "\n\n").unwrap();
        assert!(matches!(ReplayPlanner::load(&path), Err(ReplayError::Empty { .. })));
        std::fs::write(&path, "{not json").unwrap();
        assert!(matches!(ReplayPlanner::load(&path), Err(ReplayError::Parse { line: 1, .. })));
        assert!(matches!(ReplayPlanner::load(&dir.join("missing.jsonl")), Err(ReplayError::Read { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
