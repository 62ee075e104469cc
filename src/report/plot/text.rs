//! Label markup: `_{…}` and `^{…}` as SVG tspans, Unicode scripts or plain
//! text, from one parser.

/// The pieces of a label's `_{…}` / `^{…}` markup, in order: `(None, text)`
/// for plain text, `(Some('_'), group)` for a subscript, `(Some('^'), group)`
/// for a superscript (nested braces stay in the group). The one parser of
/// the markup: SVG tspans, Unicode scripts and HTML `<sub>`/`<sup>` all read
/// these runs.
#[must_use]
pub fn script_runs(s: &str) -> Vec<(Option<char>, String)> {
    let mut runs: Vec<(Option<char>, String)> = Vec::new();
    let mut chars = s.chars().peekable();
    while let Some(c) = chars.next() {
        if (c == '_' || c == '^') && chars.peek() == Some(&'{') {
            chars.next();
            let mut group = String::new();
            let mut depth = 1;
            for g in chars.by_ref() {
                match g {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    _ => {}
                }
                if depth == 0 {
                    break;
                }
                group.push(g);
            }
            runs.push((Some(c), group));
        } else {
            match runs.last_mut() {
                Some((None, text)) => text.push(c),
                _ => runs.push((None, c.to_string())),
            }
        }
    }
    runs
}

/// `_{…}` and `^{…}` as Unicode sub-/superscript characters when every
/// character of the group has one, else as `_x` / `^x` (`_(…)` for longer
/// groups), for text paths without markup (the bitmap PNGs, a terminal).
#[must_use]
pub fn unicode_scripts(s: &str) -> String {
    const SUP: [(char, char); 16] = [
        ('0', '⁰'),
        ('1', '¹'),
        ('2', '²'),
        ('3', '³'),
        ('4', '⁴'),
        ('5', '⁵'),
        ('6', '⁶'),
        ('7', '⁷'),
        ('8', '⁸'),
        ('9', '⁹'),
        ('-', '⁻'),
        ('−', '⁻'),
        ('+', '⁺'),
        ('n', 'ⁿ'),
        ('i', 'ⁱ'),
        ('q', '𐞥'),
    ];
    const SUB: [(char, char); 20] = [
        ('0', '₀'),
        ('1', '₁'),
        ('2', '₂'),
        ('3', '₃'),
        ('4', '₄'),
        ('5', '₅'),
        ('6', '₆'),
        ('7', '₇'),
        ('8', '₈'),
        ('9', '₉'),
        ('a', 'ₐ'),
        ('e', 'ₑ'),
        ('m', 'ₘ'),
        ('x', 'ₓ'),
        ('n', 'ₙ'),
        ('p', 'ₚ'),
        ('s', 'ₛ'),
        ('o', 'ₒ'),
        ('i', 'ᵢ'),
        ('j', 'ⱼ'),
    ];
    let mut out = String::with_capacity(s.len());
    for (tag, group) in script_runs(s) {
        let Some(c) = tag else {
            out.push_str(&group);
            continue;
        };
        let table: &[(char, char)] = if c == '^' { &SUP } else { &SUB };
        let mapped: Option<String> = group
            .chars()
            .map(|g| table.iter().find(|(a, _)| *a == g).map(|(_, b)| *b))
            .collect();
        // 𐞥 (superscript q) is missing from DejaVu: spell it out.
        match mapped.filter(|m| !m.contains('𐞥')) {
            Some(m) => out.push_str(&m),
            None if group.chars().count() == 1 => {
                out.push(c);
                out.push_str(&group);
            }
            None => {
                out.push(c);
                out.push('(');
                out.push_str(&group);
                out.push(')');
            }
        }
    }
    out
}

/// Relative size and baseline offsets (in units of the font size) of sub-
/// and superscripts, about those of TeX's script style.
const SCRIPT_SIZE: f64 = 0.72;
const SUP_RISE: f64 = 0.38;
const SUB_DROP: f64 = 0.22;

/// Rewrites each `<text>` whose content carries `_{…}` or `^{…}` into
/// `<tspan>`s with a smaller font and a shifted baseline (`dy`, which
/// Chromium, Firefox and resvg all honour, unlike `baseline-shift`).
#[must_use]
pub fn markup(svg: &str) -> String {
    let mut out = String::with_capacity(svg.len() + svg.len() / 16);
    let mut rest = svg;
    while let Some(start) = rest.find("<text") {
        let Some(open_end) = rest[start..].find('>').map(|i| start + i + 1) else {
            break;
        };
        let Some(close) = rest[open_end..].find("</text>").map(|i| open_end + i) else {
            break;
        };
        out.push_str(&rest[..open_end]);
        let content = &rest[open_end..close];
        if content.contains("_{") || content.contains("^{") {
            let size = attr(&rest[start..open_end], "font-size")
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(12.0);
            out.push_str(&scripts(content, size));
        } else {
            out.push_str(content);
        }
        rest = &rest[close..];
    }
    out.push_str(rest);
    out
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let i = tag.find(&key)? + key.len();
    let j = tag[i..].find('"')?;
    Some(&tag[i..i + j])
}

/// The runs of one text's content as `<tspan>`s: (offset, script) per run,
/// `dy` moving from the previous run's baseline to this one's.
fn scripts(content: &str, size: f64) -> String {
    let runs = script_runs(content)
        .into_iter()
        .map(|(tag, text)| match tag {
            Some('^') => (-SUP_RISE, true, text),
            Some(_) => (SUB_DROP, true, text),
            None => (0.0, false, text),
        });
    let mut s = String::new();
    let mut at = 0.0;
    for (off, script, text) in runs.filter(|r| !r.2.is_empty()) {
        let dy = (off - at) * size;
        at = off;
        s.push_str("<tspan");
        if dy.abs() > 1e-9 {
            s.push_str(&format!(" dy=\"{dy:.2}\""));
        }
        if script {
            s.push_str(&format!(" font-size=\"{:.2}\"", size * SCRIPT_SIZE));
        }
        s.push('>');
        s.push_str(&text);
        s.push_str("</tspan>");
    }
    s
}

/// The label with its markup removed (`φ_{J}` → `φJ`), for measuring and
/// for plain-text uses.
#[must_use]
pub fn plain(label: &str) -> String {
    label.replace("_{", "").replace("^{", "").replace('}', "")
}
