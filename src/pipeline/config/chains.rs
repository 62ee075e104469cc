//! The campaign expanded into chains: each group's N × φ × seed ladder of
//! γ̇ (decreasing), the strain rule's strain per run (first runs at least
//! `first_min`), one-off overrides, and the checks that refuse a run the
//! engine would refuse (a box smaller than two interaction ranges).

use std::collections::{BTreeMap, BTreeSet};

use super::ConfigError;
use super::schema::{CampaignSettings, Chain, RunPlan, StrainRule};
use crate::sim::Model;

fn check_rule(
    r: &StrainRule,
    name: &str,
    field: &dyn Fn(&str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    for (n, v) in [
        ("reference_gdot", r.reference_gdot),
        ("far", r.far),
        ("near", r.near),
        ("width", r.width),
        ("min", r.min),
        ("max", r.max),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(field(
                &format!("{name}.{n}"),
                format!("{v} must be finite and > 0"),
            ));
        }
    }
    if r.min > r.max {
        return Err(field(
            &format!("{name}.min"),
            format!("{} exceeds max = {}", r.min, r.max),
        ));
    }
    check_first_min(r, name, field)
}

fn check_first_min(
    r: &StrainRule,
    name: &str,
    field: &dyn Fn(&str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    if r.first_min.is_finite() && r.first_min >= 0.0 {
        Ok(())
    } else {
        Err(field(
            &format!("{name}.first_min"),
            format!("{} must be finite and >= 0", r.first_min),
        ))
    }
}

/// The smallest box the engine accepts: two interaction ranges (largest
/// diameter plus the neighbour-list skin), as `Simulation::new` checks it.
fn box_error(model: &Model, n: u64, phi: f64) -> Option<String> {
    let n_us = usize::try_from(n).ok()?;
    let l = model.box_side(n_us, phi);
    let d_max = crate::sim::units::D_SMALL * model.size_ratio.max(1.0);
    let needed = 2.0 * (d_max + crate::sim::simulation::SKIN);
    (l < needed).then(|| {
        format!(
            "N={n} at φ={phi}: box side L = {l:.3} is smaller than two interaction ranges \
             (needs >= {needed:.3}); use more particles or a lower φ"
        )
    })
}

pub(super) fn chains_of(
    c: &CampaignSettings,
    model: &Model,
    field: &dyn Fn(&str, String) -> ConfigError,
) -> Result<Vec<Chain>, ConfigError> {
    let pos = |name: &str, v: f64| -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(field(name, format!("{v} must be finite and > 0")))
        }
    };
    pos("[campaign].sample_every", c.sample_every)?;
    pos("[campaign].checkpoint_every_s", c.checkpoint_every_s)?;
    // The base rule gets the groups' checks: a negative or zero bound
    // would give runs of no strain (or of negative strain, which the
    // engine runs as zero steps) without a word.
    let r = &c.strain;
    check_rule(r, "[campaign.strain]", field)?;
    if c.group.is_empty() {
        return Err(field(
            "[[campaign.group]]",
            "no groups: the campaign has no chains".into(),
        ));
    }
    for (i, o) in c.overrides.iter().enumerate() {
        pos(&format!("[[campaign.override]][{i}].strain"), o.strain)?;
    }
    let mut used = vec![false; c.overrides.len()];
    let mut chains: Vec<Chain> = Vec::new();
    let mut seen: BTreeMap<(u64, u64, u64, u64), usize> = BTreeMap::new();
    for (gi, g) in c.group.iter().enumerate() {
        let f = |name: &str| format!("[[campaign.group]][{gi}].{name}");
        if g.n.is_empty() {
            return Err(field(&f("n"), "empty list".into()));
        }
        for (i, &n) in g.n.iter().enumerate() {
            if n < 2 || n % 2 != 0 {
                return Err(field(
                    &format!("{}[{i}]", f("n")),
                    format!("{n}: N must be even and >= 2 (half small, half big disks)"),
                ));
            }
        }
        let mut phis = g.phi.clone();
        if let Some((a, b, k)) = g.phi_linspace {
            if k < 2 {
                return Err(field(&f("phi_linspace"), format!("count {k} must be >= 2")));
            }
            phis.extend((0..k).map(|i| a + (b - a) * i as f64 / (k - 1) as f64));
        }
        if phis.is_empty() {
            return Err(field(&f("phi"), "no packing fractions".into()));
        }
        for (i, &phi) in phis.iter().enumerate() {
            if !(phi.is_finite() && phi > 0.0 && phi < 1.0) {
                return Err(field(
                    &format!("{}[{i}]", f("phi")),
                    format!("{phi}: φ must lie in (0, 1)"),
                ));
            }
        }
        if g.gdot.is_empty() {
            return Err(field(&f("gdot"), "empty γ̇ ladder".into()));
        }
        for (i, &gd) in g.gdot.iter().enumerate() {
            if !(gd.is_finite() && gd > 0.0) {
                return Err(field(
                    &format!("{}[{i}]", f("gdot")),
                    format!("{gd}: γ̇ must be finite and > 0"),
                ));
            }
        }
        if let Some(gr) = &g.strain {
            check_rule(gr, &f("strain"), field)?;
        }
        for (i, &n) in g.n.iter().enumerate() {
            for &phi in &phis {
                for &gdot in &g.gdot {
                    let point = crate::sim::StatePoint {
                        n: usize::try_from(n).unwrap_or(usize::MAX),
                        phi,
                        gdot,
                    };
                    point
                        .validate()
                        .map_err(|e| field(&format!("{}[{i}]", f("n")), e.to_string()))?;
                }
                if let Some(reason) = box_error(model, n, phi) {
                    return Err(field(&format!("{}[{i}]", f("n")), reason));
                }
            }
        }
        if let Some(w) = &g.window {
            for (n, v) in [("x_cover", w.x_cover), ("inv_znu", w.inv_znu)] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(field(
                        &f(&format!("window.{n}")),
                        format!("{v} must be finite and > 0"),
                    ));
                }
            }
            if !(w.phi_j.is_finite() && w.phi_j > 0.0 && w.phi_j < 1.0) {
                return Err(field(
                    &f("window.phi_j"),
                    format!("{}: φ_J must lie in (0, 1)", w.phi_j),
                ));
            }
        }
        let mut ladder = g.gdot.clone();
        ladder.sort_by(|a, b| b.total_cmp(a));
        let seeds = g.seeds.clone().unwrap_or_else(|| c.seeds.clone());
        if seeds.is_empty() {
            return Err(field(&f("seeds"), "empty list".into()));
        }
        for &n in &g.n {
            for &phi in &phis {
                for &seed in &seeds {
                    let mut runs = Vec::new();
                    for &gdot in &ladder {
                        if g.window.as_ref().is_some_and(|w| !w.contains(phi, gdot)) {
                            // The window only narrows as γ̇ falls: the
                            // chain ends here.
                            break;
                        }
                        let k = (n, phi.to_bits(), gdot.to_bits(), seed);
                        if let Some(prev) = seen.insert(k, gi) {
                            return Err(field(
                                &f("gdot"),
                                if prev == gi {
                                    format!(
                                        "duplicate state point φ={phi}, γ̇={gdot}, N={n}, seed={seed} (listed twice)"
                                    )
                                } else {
                                    format!(
                                        "duplicate state point φ={phi}, γ̇={gdot}, N={n}, seed={seed} (also in group {prev})"
                                    )
                                },
                            ));
                        }
                        let hit = c.overrides.iter().position(|o| {
                            o.phi.to_bits() == phi.to_bits()
                                && o.gdot.to_bits() == gdot.to_bits()
                                && o.n.is_none_or(|x| x == n)
                                && o.seed.is_none_or(|x| x == seed)
                        });
                        if let Some(i) = hit {
                            used[i] = true;
                        }
                        let rule = g.strain.as_ref().unwrap_or(r);
                        let strain = hit.map_or_else(
                            || {
                                let s = rule.strain(gdot, phi);
                                // A random start must reach steady state.
                                if runs.is_empty() {
                                    s.max(rule.first_min)
                                } else {
                                    s
                                }
                            },
                            |i| c.overrides[i].strain,
                        );
                        runs.push(RunPlan { gdot, strain });
                    }
                    if !runs.is_empty() {
                        chains.push(Chain { n, phi, seed, runs });
                    }
                }
            }
        }
    }
    if let Some(i) = used.iter().position(|u| !u) {
        let o = &c.overrides[i];
        let only = match (o.n, o.seed) {
            (None, None) => String::new(),
            (Some(n), None) => format!(", N={n}"),
            (None, Some(s)) => format!(", seed={s}"),
            (Some(n), Some(s)) => format!(", N={n}, seed={s}"),
        };
        return Err(field(
            &format!("[[campaign.override]][{i}]"),
            format!(
                "φ={}, γ̇={}{only} matches no state point of the campaign (φ and γ̇ must equal a group's values exactly)",
                o.phi, o.gdot
            ),
        ));
    }
    // Chains sharing (N, φ, seed) across groups would share a random start
    // but not a ladder: ambiguous; refuse.
    let mut ids = BTreeSet::new();
    for ch in &chains {
        if !ids.insert(ch.id()) {
            return Err(field(
                "[[campaign.group]]",
                format!(
                    "duplicate state point: chain {} appears in two groups",
                    ch.id()
                ),
            ));
        }
    }
    Ok(chains)
}
