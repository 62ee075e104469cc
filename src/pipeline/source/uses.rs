//! Which sibling stage files a stage file names: read by `build.rs` (which
//! includes this file) to emit `JAMMING_STAGE_USES`, and by
//! [`super`]'s tests. No crate items here: the build script compiles it alone.

/// The sibling stage files that `text` (a stage file up to its tests) names
/// through `super::` or `stages::`, sorted. A name inside a braced group
/// (`super::{fits_plain::Settings, hardcore}`) counts wherever it stands:
/// naming too much over-reports staleness, which is the safe side.
pub fn stage_uses(text: &str, stems: &[String], own: &str) -> Vec<String> {
    let mut used = std::collections::BTreeSet::new();
    for marker in ["super::", "stages::"] {
        for (at, _) in text.match_indices(marker) {
            let rest = &text[at + marker.len()..];
            let span = if rest.starts_with('{') {
                let mut depth = 0usize;
                let end = rest.char_indices().find_map(|(i, c)| {
                    match c {
                        '{' => depth += 1,
                        '}' => depth -= 1,
                        _ => {}
                    }
                    (depth == 0).then_some(i)
                });
                end.map_or(rest, |end| &rest[..end])
            } else {
                rest
            };
            let idents = span
                .split(|c: char| !(c.is_alphanumeric() || c == '_'))
                .filter(|w| !w.is_empty());
            for w in if rest.starts_with('{') {
                idents.collect::<Vec<_>>()
            } else {
                idents.take(1).collect()
            } {
                if w != own && stems.iter().any(|s| s == w) {
                    used.insert(w.to_string());
                }
            }
        }
    }
    used.into_iter().collect()
}
