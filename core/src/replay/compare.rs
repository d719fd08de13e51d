//! Two planner answers side by side: the choice, each frontier's words and score aligned by
//! id, the confidence, the reasoning as a word-level diff, the latency.

use crate::policy::{PlannerAnswer, TokenUsage};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// One frontier's line in a comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrontierRow {
    pub frontier_id: usize,
    pub a: Option<(String, Option<f32>)>,
    pub b: Option<(String, Option<f32>)>,
}

/// A piece of a word-level diff of `a` into `b`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub enum WordDiff {
    Same(String),
    Removed(String),
    Added(String),
}

/// Two answers compared.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    pub a_label: String,
    pub b_label: String,
    pub a_planner: String,
    pub b_planner: String,
    pub a_chosen: Option<usize>,
    pub b_chosen: Option<usize>,
    pub a_confidence: Option<f32>,
    pub b_confidence: Option<f32>,
    pub a_latency_ms: Option<f64>,
    pub b_latency_ms: Option<f64>,
    /// Token counts, where the endpoint reported them.
    pub a_usage: Option<TokenUsage>,
    pub b_usage: Option<TokenUsage>,
    pub frontiers: Vec<FrontierRow>,
    pub reasoning_diff: Vec<WordDiff>,
    /// Each difference in a line ("the choice: 3 -> 5", "frontier 2's score: 4 -> 7", ...).
    pub differences: Vec<String>,
}

/// The word-level diff of `a` into `b` (longest common subsequence of whitespace-separated
/// words; runs of the same kind merged).
#[must_use]
pub fn word_diff(a: &str, b: &str) -> Vec<WordDiff> {
    let (x, y): (Vec<&str>, Vec<&str>) = (a.split_whitespace().collect(), b.split_whitespace().collect());
    let (n, m) = (x.len(), y.len());
    let mut lcs = vec![vec![0u32; m + 1]; n + 1];
    for i in (0..n).rev() {
        for j in (0..m).rev() {
            lcs[i][j] = if x[i] == y[j] { lcs[i + 1][j + 1] + 1 } else { lcs[i + 1][j].max(lcs[i][j + 1]) };
        }
    }
    let mut out: Vec<WordDiff> = Vec::new();
    let mut push = |d: WordDiff| {
        let merged = match (out.last_mut(), &d) {
            (Some(WordDiff::Same(s)), WordDiff::Same(w))
            | (Some(WordDiff::Removed(s)), WordDiff::Removed(w))
            | (Some(WordDiff::Added(s)), WordDiff::Added(w)) => {
                s.push(' ');
                s.push_str(w);
                true
            }
            _ => false,
        };
        if !merged {
            out.push(d);
        }
    };
    let (mut i, mut j) = (0, 0);
    while i < n || j < m {
        if i < n && j < m && x[i] == y[j] {
            push(WordDiff::Same(x[i].into()));
            (i, j) = (i + 1, j + 1);
        } else if j < m && (i == n || lcs[i][j + 1] >= lcs[i + 1][j]) {
            push(WordDiff::Added(y[j].into()));
            j += 1;
        } else {
            push(WordDiff::Removed(x[i].into()));
            i += 1;
        }
    }
    out
}

/// How often each frontier was chosen over repeated answers (`None`: no usable choice).
#[must_use]
pub fn choice_distribution(answers: &[PlannerAnswer]) -> BTreeMap<Option<usize>, usize> {
    let mut d = BTreeMap::new();
    for a in answers {
        *d.entry(a.chosen_frontier).or_insert(0) += 1;
    }
    d
}

fn show(v: Option<usize>) -> String {
    v.map_or("none".into(), |f| f.to_string())
}

impl Comparison {
    /// Compares answer `a` (say, the recorded one) with `b` (a new one).
    #[must_use]
    pub fn new(a_label: &str, a: &PlannerAnswer, a_latency_ms: Option<f64>, b_label: &str, b: &PlannerAnswer, b_latency_ms: Option<f64>) -> Self {
        let ids: BTreeSet<usize> = a.per_frontier.iter().chain(&b.per_frontier).map(|o| o.frontier_id).collect();
        let of = |ans: &PlannerAnswer, id: usize| ans.per_frontier.iter().find(|o| o.frontier_id == id).map(|o| (o.description.clone(), o.score));
        let frontiers: Vec<FrontierRow> = ids.into_iter().map(|id| FrontierRow { frontier_id: id, a: of(a, id), b: of(b, id) }).collect();
        let mut differences = Vec::new();
        if a.chosen_frontier != b.chosen_frontier {
            differences.push(format!("the choice: {} -> {}", show(a.chosen_frontier), show(b.chosen_frontier)));
        }
        if a.confidence != b.confidence {
            differences.push(format!("the confidence: {:?} -> {:?}", a.confidence, b.confidence));
        }
        for r in &frontiers {
            match (&r.a, &r.b) {
                (Some((da, sa)), Some((db, sb))) => {
                    if sa != sb {
                        differences.push(format!("frontier {}'s score: {sa:?} -> {sb:?}", r.frontier_id));
                    }
                    if da != db {
                        differences.push(format!("frontier {}'s description changed", r.frontier_id));
                    }
                }
                (Some(_), None) => differences.push(format!("frontier {} is described only in {a_label}", r.frontier_id)),
                (None, Some(_)) => differences.push(format!("frontier {} is described only in {b_label}", r.frontier_id)),
                (None, None) => {}
            }
        }
        if a.reasoning != b.reasoning {
            differences.push("the reasoning changed".into());
        }
        Self {
            a_label: a_label.into(),
            b_label: b_label.into(),
            a_planner: a.planner.clone(),
            b_planner: b.planner.clone(),
            a_chosen: a.chosen_frontier,
            b_chosen: b.chosen_frontier,
            a_confidence: a.confidence,
            b_confidence: b.confidence,
            a_latency_ms,
            b_latency_ms,
            a_usage: a.usage,
            b_usage: b.usage,
            frontiers,
            reasoning_diff: word_diff(&a.reasoning, &b.reasoning),
            differences,
        }
    }

    /// The comparison as markdown: a summary table, the frontiers, the reasoning diff
    /// (`~~removed~~`, `**added**`) and the differences named.
    #[must_use]
    pub fn markdown(&self) -> String {
        let ms = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.0} ms"));
        let tokens = |u: Option<TokenUsage>| u.map_or("-".into(), |u| format!("{} in, {} out", u.prompt_tokens, u.completion_tokens));
        let mut s = format!(
            "| | {} | {} |\n|---|---|---|\n| planner | {} | {} |\n| chosen frontier | {} | {} |\n| confidence | {:?} | {:?} |\n| latency | {} | {} |\n| tokens | {} | {} |\n\n",
            self.a_label,
            self.b_label,
            self.a_planner,
            self.b_planner,
            show(self.a_chosen),
            show(self.b_chosen),
            self.a_confidence,
            self.b_confidence,
            ms(self.a_latency_ms),
            ms(self.b_latency_ms),
            tokens(self.a_usage),
            tokens(self.b_usage)
        );
        s.push_str(&format!("| frontier | {} | {} |\n|---:|---|---|\n", self.a_label, self.b_label));
        let cell = |c: &Option<(String, Option<f32>)>| {
            c.as_ref().map_or("-".into(), |(d, sc)| format!("{} ({})", d.replace('|', "/"), sc.map_or("no score".into(), |v| format!("{v}"))))
        };
        for r in &self.frontiers {
            s.push_str(&format!("| {} | {} | {} |\n", r.frontier_id, cell(&r.a), cell(&r.b)));
        }
        s.push_str("\nReasoning (~~only in the first~~, **only in the second**):\n\n");
        let words: Vec<String> = self
            .reasoning_diff
            .iter()
            .map(|d| match d {
                WordDiff::Same(w) => w.clone(),
                WordDiff::Removed(w) => format!("~~{w}~~"),
                WordDiff::Added(w) => format!("**{w}**"),
            })
            .collect();
        s.push_str(&words.join(" "));
        s.push_str("\n\nDifferences:\n\n");
        if self.differences.is_empty() {
            s.push_str("- none\n");
        }
        for d in &self.differences {
            s.push_str(&format!("- {d}\n"));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn word_diffs_keep_the_common_words_and_merge_runs() {
        let d = word_diff("the hallway leads to bedrooms", "the kitchen leads to the bedrooms");
        assert_eq!(
            d,
            vec![
                WordDiff::Same("the".into()),
                WordDiff::Added("kitchen".into()),
                WordDiff::Removed("hallway".into()),
                WordDiff::Same("leads to".into()),
                WordDiff::Added("the".into()),
                WordDiff::Same("bedrooms".into()),
            ]
        );
        assert!(word_diff("", "").is_empty());
        assert_eq!(word_diff("a b", ""), vec![WordDiff::Removed("a b".into())]);
    }
}
