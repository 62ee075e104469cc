//! A plan on the terminal and as JSON: what `jamming run` prints before it
//! runs and `jamming status` prints instead of running.

use jamming::pipeline::config::Config;
use jamming::pipeline::{Plan, PlanItem, Selection, Status};
use jamming::store::Store;

/// Prints the plan: counts per stage and status, stale runs by name.
pub fn print_plan(plan: &Plan) {
    let counts = plan.counts();
    let mut stages: Vec<String> = Vec::new();
    for i in &plan.items {
        if !stages.contains(&i.stage) {
            stages.push(i.stage.clone());
        }
    }
    outln!(
        "{:<16} {:>7} {:>7} {:>7} {:>8}",
        "stage",
        "cached",
        "stale",
        "to run",
        "pending"
    );
    for s in &stages {
        let c = |st: Status| counts.get(&(s.clone(), st)).copied().unwrap_or(0);
        outln!(
            "{:<16} {:>7} {:>7} {:>7} {:>8}",
            s,
            c(Status::Cached),
            c(Status::Stale),
            c(Status::ToRun),
            c(Status::Pending)
        );
    }
    let stale: Vec<_> = plan
        .items
        .iter()
        .filter(|i| i.status == Status::Stale)
        .collect();
    if !stale.is_empty() {
        outln!(
            "stale by code: {} cached outputs were made by other source; they are kept, not rerun \
             (bump the stage's version or delete them to recompute; `jamming status` lists them)",
            stale.len()
        );
        for i in stale.iter().take(3) {
            outln!(
                "  e.g. {} {} {}",
                i.stage,
                i.label,
                i.key.as_ref().map_or("", jamming::store::Key::as_str)
            );
        }
    }
    let ps = plan.particle_steps_to_run();
    outln!(
        "to simulate: {:.3e} particle-steps ≈ {} core-hours at {:.2e} particle-steps/core-s",
        ps as f64,
        core_hours(plan.core_hours_to_run()),
        plan.throughput
    );
}

/// `--explain`: every stage run that is not cached, with its reason;
/// cached runs as one count.
pub fn print_explain(plan: &Plan) {
    let cached = plan
        .items
        .iter()
        .filter(|i| i.status == Status::Cached)
        .count();
    if cached == plan.items.len() {
        outln!("explain: {cached} cached stage runs reused; nothing else to run");
        return;
    }
    outln!("explain: {cached} cached stage runs reused; the others:");
    for i in plan.items.iter().filter(|i| i.status != Status::Cached) {
        let label = if i.label.is_empty() { "-" } else { &i.label };
        outln!(
            "  {:<8} {:<16} {:<44} {}",
            i.status.name(),
            i.stage,
            label,
            i.reason
        );
    }
}

/// One stage run of the plan as JSON (`selected`: whether this run
/// computes it, under `--only`, `--until` or `--chain`).
fn item_json(i: &PlanItem, selected: bool) -> serde_json::Value {
    serde_json::json!({
        "selected": selected,
        "unit": i.unit.name(),
        "stage": i.stage,
        "label": i.label,
        "key": i.key,
        "status": i.status.name(),
        "reason": i.reason.word(),
        "why": i.reason.to_string(),
        "detail": i.reason,
        "particle_steps": i.particle_steps,
    })
}

/// The plan as one JSON object: what `--dry-run --json` and `status --json`
/// print. Every item of the plan is listed; the totals to run are those of
/// the items `select` computes, as the text plan's header states them.
pub fn plan_json(
    plan: &Plan,
    select: &Selection,
    config: &Config,
    store: &Store,
    basis: &str,
) -> serde_json::Value {
    let mut counts = serde_json::Map::new();
    for ((stage, status), n) in plan.counts() {
        let e = counts.entry(stage).or_insert_with(
            || serde_json::json!({"cached": 0, "stale": 0, "to_run": 0, "pending": 0}),
        );
        e[status.name().replace(' ', "_")] = serde_json::json!(n);
    }
    let part = plan.selected(select);
    serde_json::json!({
        "config": config.path.display().to_string(),
        "preset": config.preset,
        "store": store.root().display().to_string(),
        "selection": select.to_json(),
        "counts": counts,
        "particle_steps_to_run": part.particle_steps_to_run(),
        "core_hours_to_run": part.core_hours_to_run(),
        "particle_steps_per_core_second": plan.throughput,
        "throughput_basis": basis,
        "items": plan
            .items
            .iter()
            .map(|i| item_json(i, select.wants(&i.stage, &i.unit)))
            .collect::<Vec<_>>(),
    })
}

/// Columns on a terminal (combining marks such as the dot of γ̇ take
/// none), so that a padded table stays aligned.
#[must_use]
pub fn width(s: &str) -> usize {
    unicode_width::UnicodeWidthStr::width(s)
}

/// `s` padded with spaces on the right to `w` terminal columns ([`width`]).
#[must_use]
pub fn pad_right(s: &str, w: usize) -> String {
    format!("{s}{}", " ".repeat(w.saturating_sub(width(s))))
}

/// `s` padded with spaces on the left to `w` terminal columns ([`width`]).
#[must_use]
pub fn pad_left(s: &str, w: usize) -> String {
    format!("{}{s}", " ".repeat(w.saturating_sub(width(s))))
}

/// Core-hours with three significant digits, so a small cost does not
/// print as 0.000 (nothing to run prints as 0).
pub fn core_hours(h: f64) -> String {
    if h <= 0.0 {
        "0".into()
    } else if h >= 0.1 {
        format!("{h:.3}")
    } else {
        format!("{h:.2e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn width_counts_columns_not_combining_marks() {
        assert_eq!(width("γ̇"), 1);
        assert_eq!("γ̇".chars().count(), 2);
        assert_eq!(width("drop 1 lowest γ̇"), 15);
        assert_eq!(pad_right("γ̇", 3), "γ̇  ");
        assert_eq!(pad_left("β", 3), "  β");
        // Wider than asked: as it is.
        assert_eq!(pad_left("abcd", 2), "abcd");
    }

    #[test]
    fn small_costs_keep_their_digits() {
        assert_eq!(core_hours(0.0), "0");
        assert_eq!(core_hours(1.2403), "1.240");
        assert_eq!(core_hours(7.64e-5), "7.64e-5");
    }
}
