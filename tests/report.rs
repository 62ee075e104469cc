//! The report: every figure of the paper exists as a valid, non-empty SVG and
//! PNG, index.html references each, a rewrite is byte-identical, missing data
//! become "no data" panels, and a real browser loads every image.

use std::path::{Path, PathBuf};
use std::process::Command;

use jamming::report::figures::{self, NAMES};
use jamming::report::frame::Column;
#[cfg(feature = "png-from-svg")]
use jamming::report::plot::rasterise;
use jamming::report::plot::{Axis, Figure, LegendAt, Panel, Pt, Series, legend_labels};
use jamming::report::style::mark;
use jamming::report::{ReportInput, render, synthetic, verdict, write_all};

/// Fraction of non-white pixels a PNG must have to count as "plot content".
/// Axes, ticks and labels of one panel alone cover ~1 % of its pixels, and a
/// blank canvas has 0, so 0.5 % separates "drew something" from "blank".
const MIN_INK: f64 = 0.005;

fn ink(png: &[u8]) -> f64 {
    let img = image::load_from_memory(png)
        .expect("a decodable PNG")
        .to_rgb8();
    let dark = img
        .pixels()
        .filter(|p| p.0.iter().any(|&c| c < 200))
        .count();
    dark as f64 / (f64::from(img.width()) * f64::from(img.height()))
}

/// Coloured (non-grey) pixels: data markers and curves; axes and text are
/// black or grey.
fn colour_pixels(png: &[u8]) -> usize {
    let img = image::load_from_memory(png)
        .expect("a decodable PNG")
        .to_rgb8();
    img.pixels()
        .filter(|p| {
            let [r, g, b] = p.0;
            let (mx, mn) = (r.max(g).max(b), r.min(g).min(b));
            mx - mn > 60
        })
        .count()
}

fn target_dir() -> PathBuf {
    // Tests run with the package root as cwd.
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target")
}

fn check_report_dir(dir: &Path) {
    let html = std::fs::read_to_string(dir.join("index.html")).expect("index.html");
    let md = std::fs::read_to_string(dir.join("report.md")).expect("report.md");
    for name in NAMES {
        let svg_path = dir.join("figures").join(format!("{name}.svg"));
        let png_path = dir.join("figures").join(format!("{name}.png"));
        let svg = std::fs::read_to_string(&svg_path)
            .unwrap_or_else(|e| panic!("{}: {e}", svg_path.display()));
        assert!(
            svg.trim_start().starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{name}.svg is not an SVG document"
        );
        let elements = svg.matches("<polygon").count()
            + svg.matches("<polyline").count()
            + svg.matches("<text").count();
        // A plot has axes, ticks and labels; a no-data panel at least its
        // frame and the reason.
        assert!(
            elements >= 5 || svg.contains("no data:"),
            "{name}.svg has {elements} drawing elements"
        );
        let png =
            std::fs::read(&png_path).unwrap_or_else(|e| panic!("{}: {e}", png_path.display()));
        let f = ink(&png);
        assert!(
            f >= MIN_INK,
            "{name}.png is nearly blank: {:.4} of pixels inked",
            f
        );
        assert!(
            html.contains(&format!("src=\"figures/{name}.png\"")),
            "index.html lacks {name}.png"
        );
        assert!(
            html.contains(&format!("href=\"figures/{name}.svg\"")),
            "index.html lacks {name}.svg"
        );
        assert!(
            md.contains(&format!("(figures/{name}.svg)")),
            "report.md lacks {name}.svg"
        );
    }
}

#[test]
fn ink_rejects_a_blank_png() {
    // The helper must be able to fail: an all-white image has no ink.
    let blank = image::RgbImage::from_pixel(50, 40, image::Rgb([255, 255, 255]));
    let mut bytes = Vec::new();
    blank
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .expect("encode");
    assert!(ink(&bytes) < MIN_INK);
    assert_eq!(colour_pixels(&bytes), 0);
}

#[test]
fn synthetic_campaign_gives_every_figure() {
    let dir = target_dir().join("report-synthetic");
    let input = synthetic::campaign();
    write_all(&input, &dir).expect("write report");
    check_report_dir(&dir);
    // With every table present no panel may fall back to "no data".
    for name in NAMES {
        let svg =
            std::fs::read_to_string(dir.join("figures").join(format!("{name}.svg"))).expect("svg");
        assert!(
            !svg.contains("no data:"),
            "{name} has a no-data panel on a full synthetic campaign"
        );
        let png = std::fs::read(dir.join("figures").join(format!("{name}.png"))).expect("png");
        assert!(
            colour_pixels(&png) > 100,
            "{name}.png shows no coloured data"
        );
    }
    let html = std::fs::read_to_string(dir.join("index.html")).expect("html");
    for s in [
        "Table I",
        "0.84335 ± 0.00010",
        "stable at 5.0 ± 0.4",
        "tables/averages.csv",
        "Provenance",
        "2026-12-01",
    ] {
        assert!(html.contains(s), "index.html lacks {s:?}");
    }
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "index.html must not reach the network"
    );
}

#[test]
fn rewriting_an_unchanged_input_is_byte_identical() {
    let input = synthetic::campaign();
    let a = render(&input).expect("first");
    let b = render(&input).expect("second");
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.path, y.path);
        assert!(
            x.bytes == y.bytes,
            "{} differs between two renders",
            x.path.display()
        );
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    write_all(&input, tmp.path()).expect("write 1");
    let first: Vec<Vec<u8>> = a
        .iter()
        .map(|o| std::fs::read(tmp.path().join(&o.path)).expect("read"))
        .collect();
    write_all(&input, tmp.path()).expect("write 2");
    for (o, before) in a.iter().zip(first) {
        let after = std::fs::read(tmp.path().join(&o.path)).expect("read");
        assert!(after == before, "{} changed on rewrite", o.path.display());
    }
}

#[test]
fn missing_stages_become_no_data_panels() {
    let full = synthetic::campaign();
    let mut only_avg = ReportInput {
        program_version: "t".into(),
        ..ReportInput::default()
    };
    only_avg
        .tables
        .insert("averages".into(), full.tables["averages"].clone());
    let tmp = tempfile::tempdir().expect("tempdir");
    write_all(&only_avg, tmp.path()).expect("write");
    check_report_dir(tmp.path());
    for name in [
        "chisq-p-s",
        "fitparams",
        "omeganu",
        "I-vs-phi",
        "fA3",
        "p-s-scaled",
    ] {
        let svg = std::fs::read_to_string(tmp.path().join("figures").join(format!("{name}.svg")))
            .expect("svg");
        assert!(
            svg.contains("no data:"),
            "{name} should say why it has no data"
        );
    }
    for name in ["params", "p-s-raw", "Bp-Bs", "sop"] {
        let svg = std::fs::read_to_string(tmp.path().join("figures").join(format!("{name}.svg")))
            .expect("svg");
        assert!(!svg.contains("no data:"), "{name} only needs the averages");
    }
    // And with nothing at all every figure still exists and says so.
    let empty = ReportInput::default();
    let out = render(&empty).expect("render empty");
    assert_eq!(
        out.iter()
            .filter(|o| o.path.extension().is_some_and(|e| e == "png"))
            .count(),
        NAMES.len()
    );
}

/// Loads index.html in headless Chromium and reads back how many images
/// decoded (the page's script writes it into the DOM).
fn chromium_check(dir: &Path, screenshot: &Path) -> Option<(usize, usize)> {
    let bin = ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| {
            Command::new(b)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        });
    let Some(bin) = bin else {
        assert!(
            std::env::var("CI").map(|v| v != "true").unwrap_or(true),
            "CI=true but no chromium is installed: .ci/run must install it"
        );
        println!("SKIP: chromium is not installed; the browser check of index.html did not run");
        return None;
    };
    let url = format!(
        "file://{}",
        dir.join("index.html")
            .canonicalize()
            .expect("index.html")
            .display()
    );
    let flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--virtual-time-budget=10000",
    ];
    let profile = tempfile::tempdir().expect("profile dir");
    let dom = Command::new(bin)
        .args(flags)
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg("--dump-dom")
        .arg(&url)
        .output()
        .expect("run chromium");
    let dom = String::from_utf8_lossy(&dom.stdout).to_string();
    let attr = |name: &str| -> usize {
        let tag = format!("{name}=\"");
        let start = dom.find(&tag).unwrap_or_else(|| {
            panic!(
                "no {name} in the dumped DOM:\n{}",
                &dom[..dom.len().min(2000)]
            )
        });
        let rest = &dom[start + tag.len()..];
        rest[..rest.find('"').expect("closing quote")]
            .parse()
            .unwrap_or_else(|_| panic!("{name} not a number: {rest:.40}"))
    };
    let (loaded, total) = (attr("data-loaded"), attr("data-total"));
    let profile2 = tempfile::tempdir().expect("profile dir");
    let shot = Command::new(bin)
        .args(flags)
        .arg(format!("--user-data-dir={}", profile2.path().display()))
        .arg(format!("--screenshot={}", screenshot.display()))
        .arg("--window-size=1200,3000")
        .arg(&url)
        .output()
        .expect("run chromium for the screenshot");
    assert!(
        shot.status.success(),
        "screenshot failed: {}",
        String::from_utf8_lossy(&shot.stderr)
    );
    Some((loaded, total))
}

#[test]
fn browser_loads_every_figure() {
    let dir = target_dir().join("report-browser");
    write_all(&synthetic::campaign(), &dir).expect("write report");
    let shot = target_dir().join("report-screenshot-synthetic.png");
    if let Some((loaded, total)) = chromium_check(&dir, &shot) {
        assert_eq!(
            total,
            NAMES.len(),
            "index.html should show every figure once"
        );
        assert_eq!(
            loaded, total,
            "only {loaded} of {total} images loaded in Chromium"
        );
        let png = std::fs::read(&shot).expect("screenshot written");
        assert!(ink(&png) >= MIN_INK, "the screenshot is blank");
    }
}

/// `jamming run --preset smoke`, then `jamming report` twice: every figure
/// exists and is valid, the second report rewrites identical bytes, and a
/// browser loads every image of the real report.
#[test]
fn smoke_campaign_report_end_to_end() {
    let exe = env!("CARGO_BIN_EXE_jamming");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().expect("tempdir");
    let (store, reports) = (tmp.path().join("data"), tmp.path().join("reports"));
    let jam = |args: &[&str]| {
        let out = Command::new(exe)
            .current_dir(&root)
            .args(args)
            .arg("--store")
            .arg(&store)
            .arg("--reports")
            .arg(&reports)
            .args(["--threads", "2"])
            .output()
            .expect("run jamming");
        assert!(
            out.status.success(),
            "jamming {args:?} failed:\n{}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).expect("utf8 stdout")
    };
    let ran = jam(&["run", "--preset", "smoke"]);
    let reported = jam(&["report", "--preset", "smoke"]);
    check_report_dir(&reports);
    // The end of `jamming run` (and of `jamming report`): the banner's
    // verdicts, one line per analysis, and the page to open.
    let md = std::fs::read_to_string(reports.join("report.md")).expect("md");
    let banner_verdicts: Vec<&str> = md
        .lines()
        .skip_while(|l| !l.starts_with("**Verdicts:**"))
        .skip(1)
        .filter(|l| l.starts_with("- **"))
        .collect();
    assert!(banner_verdicts.len() >= 5, "{banner_verdicts:?}");
    for out in [&ran, &reported] {
        let tail: Vec<&str> = out.lines().skip_while(|l| *l != "verdicts:").collect();
        assert_eq!(
            tail.len(),
            banner_verdicts.len() + 2,
            "verdicts: + one line per verdict + open:\n{out}"
        );
        for (line, v) in tail[1..].iter().zip(&banner_verdicts) {
            let analysis = v
                .trim_start_matches("- **")
                .split(":**")
                .next()
                .expect("analysis");
            let analysis = jamming::report::plot::unicode_scripts(
                &analysis.replace("<sub>", "_{").replace("</sub>", "}"),
            );
            assert!(
                line.starts_with(&format!("  {analysis}: ")),
                "{line:?} vs {v:?}"
            );
        }
        assert_eq!(
            tail.last().copied(),
            Some(format!("open {}", reports.join("index.html").display()).as_str())
        );
    }
    let snapshot = |dir: &Path| -> Vec<(PathBuf, Vec<u8>)> {
        let mut files = Vec::new();
        for sub in ["", "figures", "tables"] {
            let d = dir.join(sub);
            for e in std::fs::read_dir(&d).expect("ls") {
                let p = e.expect("entry").path();
                if p.is_file() {
                    files.push((p.clone(), std::fs::read(&p).expect("read")));
                }
            }
        }
        files.sort();
        files
    };
    let first = snapshot(&reports);
    // A file edited by hand is drawn again, though nothing else changed
    // (the report's stamp lets an unchanged report skip rendering).
    assert!(
        reports.join(".report-stamp").is_file(),
        "the stamp is written"
    );
    std::fs::write(reports.join("figures").join("params.svg"), "edited").expect("edit");
    std::fs::remove_file(reports.join("report.md")).expect("rm");
    jam(&["report", "--preset", "smoke"]);
    let second = snapshot(&reports);
    assert_eq!(
        first.len(),
        second.len(),
        "the rewrite changed the file set"
    );
    for ((p, a), (_, b)) in first.iter().zip(&second) {
        assert!(a == b, "{} changed on an unchanged store", p.display());
    }
    let html = std::fs::read_to_string(reports.join("index.html")).expect("html");
    assert!(
        html.contains("smoke"),
        "the campaign section names the preset"
    );
    let shot = target_dir().join("report-screenshot.png");
    if let Some((loaded, total)) = chromium_check(&reports, &shot) {
        // The paper's figures plus the forecast's budget and
        // forecast-versus-fits figures.
        assert_eq!(total, NAMES.len() + 2, "images on the page");
        assert_eq!(
            loaded, total,
            "only {loaded} of {total} images loaded in Chromium"
        );
    }
}

fn figure<'a>(figs: &'a [Figure], name: &str) -> &'a Figure {
    figs.iter()
        .find(|f| f.name == name)
        .unwrap_or_else(|| panic!("no figure {name}"))
}

/// x-range of the filled (result) points of a panel.
fn filled_x_range(p: &Panel) -> (f64, f64) {
    p.series
        .iter()
        .filter(|s| s.mark.filled)
        .flat_map(|s| &s.points)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), q| {
            (l.min(q.x), h.max(q.x))
        })
}

#[test]
fn fit_curves_lie_within_their_windows() {
    let figs = figures::all(&synthetic::campaign());
    // p-s-scaled: the scaling function only over the window's |x| ≤ x_max
    // (the dashed lines). Relative slack 1e-9: the curve's ends are data x.
    let scaled = figure(&figs, "p-s-scaled");
    for p in &scaled.panels {
        let xmax = p.vlines.iter().map(|v| v.0.abs()).fold(0.0, f64::max);
        assert!(xmax > 0.0, "{}: no window lines", p.title);
        assert!(!p.lines.is_empty(), "{}: no fitted curve", p.title);
        for l in &p.lines {
            for &(x, _) in &l.points {
                assert!(
                    x.abs() <= xmax * (1.0 + 1e-9),
                    "{}: curve at x = {x} outside |x| ≤ {xmax}",
                    p.title
                );
            }
        }
    }
    // I(φ), μ(φ): over the fitted points' φ, not beyond (and not to φ_J).
    for name in ["I-vs-phi", "mu-vs-phi"] {
        let p = &figure(&figs, name).panels[0];
        let (lo, hi) = filled_x_range(p);
        assert!(!p.lines.is_empty(), "{name}: no fit drawn");
        for l in &p.lines {
            for &(x, _) in &l.points {
                assert!(
                    x >= lo - 1e-12 && x <= hi + 1e-12,
                    "{name}: curve at φ = {x} outside the fitted {lo}..{hi}"
                );
            }
        }
    }
    let p = &figure(&figs, "sop-vs-gdot").panels[0];
    let (lo, hi) = filled_x_range(p);
    for &(x, _) in p.lines.iter().flat_map(|l| &l.points) {
        assert!(
            x >= lo * (1.0 - 1e-9) && x <= hi * (1.0 + 1e-9),
            "μ(γ̇) fit at γ̇ = {x}"
        );
    }
}

#[test]
fn implausible_and_inconsistent_fits_are_marked() {
    let input = synthetic::campaign();
    let t = &input.tables["fits_plain"];
    let v = t.strs("verdict").expect("verdict");
    let obs = t.strs("observable").expect("observable");
    let not_ok_drawn = (0..v.len())
        .filter(|&i| obs[i] == "p" && (v[i] == "implausible" || v[i] == "not_self_consistent"))
        .count();
    assert!(not_ok_drawn > 0, "the fixture must carry a non-ok fit");
    let figs = figures::all(&input);
    // Every window-scan panel of p shows exactly those fits, hollow.
    let fp = figure(&figs, "fitparams");
    let hollow = fp.panels[0]
        .series
        .iter()
        .filter(|s| !s.mark.filled)
        .map(|s| s.points.len())
        .sum::<usize>();
    assert_eq!(hollow, not_ok_drawn, "hollow points in fitparams (a)");
    assert!(fp.panels[0].notes.iter().any(|n| n.contains("hollow")));
    // No line joins across a failed window: three windows of one x_max,
    // the middle one implausible, leave no joined series spanning it.
    let mut three = input.clone();
    let n3 = |v: Vec<f64>| Column::F64(v);
    three.tables.insert(
        "fits_plain".into(),
        jamming::report::frame::Frame::new()
            .with("observable", Column::Str(vec!["p".into(); 3]))
            .with("gdot_max", n3(vec![1e-5, 1e-4, 1e-3]))
            .with("x_max", n3(vec![0.4; 3]))
            .with("chi2_dof", n3(vec![1.0, 1.1, 1.2]))
            .with("phiJ", n3(vec![0.843, 0.842, 0.841]))
            .with("phiJ_err", n3(vec![1e-4; 3]))
            .with(
                "verdict",
                Column::Str(vec!["ok".into(), "implausible".into(), "ok".into()]),
            ),
    );
    let figs3 = figures::all(&three);
    let panel = &figure(&figs3, "fitparams").panels[0];
    for s in panel.series.iter().filter(|s| s.connect) {
        let lo = s.points.iter().map(|q| q.x).fold(f64::INFINITY, f64::min);
        let hi = s.points.iter().map(|q| q.x).fold(0.0, f64::max);
        assert!(
            !(lo < 1.5e-5 && hi > 0.7e-3),
            "a line joins across the failed window"
        );
        assert!(s.mark.filled);
    }
    assert_eq!(
        panel
            .series
            .iter()
            .filter(|s| !s.mark.filled)
            .map(|s| s.points.len())
            .sum::<usize>(),
        1,
        "the implausible window is drawn, hollow"
    );
    // With no ok plain fit of p, the collapse still shows the best window
    // but marks its curve as not a result.
    let mut bad = input.clone();
    let f = bad.tables.get_mut("fits_plain").expect("fits_plain");
    f.push("verdict", Column::Str(vec!["implausible".into(); v.len()]));
    let figs = figures::all(&bad);
    let p = &figure(&figs, "p-s-scaled").panels[0];
    assert!(
        p.notes
            .iter()
            .any(|n| n.contains("implausible") && n.contains("not a result")),
        "{:?}",
        p.notes
    );
    let l = p.lines.first().expect("a curve");
    assert!(
        l.label
            .as_deref()
            .is_some_and(|s| s.contains("implausible")),
        "{:?}",
        l.label
    );
    assert_ne!(
        l.color,
        plotters::style::RGBColor(200, 30, 30),
        "not in the fit red"
    );
    // The state point that failed the drift test is hollow in p-s-raw.
    let raw = figure(&figs, "p-s-raw");
    assert!(
        raw.panels[0]
            .series
            .iter()
            .any(|s| !s.mark.filled && s.label.is_empty())
    );
    assert!(raw.caption.contains("Hollow markers"));
}

#[test]
fn every_legend_entry_has_a_drawn_series() {
    // A labelled series with nothing drawable (negative on a log axis) must
    // not reach the legend; one with points must.
    let mut p = Panel::new("(a)", Axis::lin("x"), Axis::log("y"));
    p.legend = LegendAt::UpperLeft;
    p.series.push(Series {
        label: "drawn series".into(),
        mark: mark(0),
        points: vec![
            Pt {
                x: 1.0,
                y: 1.0,
                yerr: None,
            },
            Pt {
                x: 2.0,
                y: 3.0,
                yerr: None,
            },
        ],
        connect: true,
    });
    p.series.push(Series {
        label: "ghost series".into(),
        mark: mark(1),
        points: vec![Pt {
            x: 1.0,
            y: -1.0,
            yerr: None,
        }],
        connect: false,
    });
    assert_eq!(legend_labels(&p), ["drawn series"]);
    let f = Figure {
        name: "t".into(),
        caption: String::new(),
        columns: 1,
        panels: vec![p],
    };
    let svg = f.to_svg().expect("svg");
    assert!(svg.contains("drawn series"));
    assert!(
        !svg.contains("ghost series"),
        "a legend entry without a drawn series"
    );
    // Every figure of the synthetic campaign: each legend label is drawn as
    // text, and each label not in the legend (empty series) is not.
    for f in figures::all(&synthetic::campaign()) {
        let svg = f.to_svg().expect("svg");
        for p in &f.panels {
            if p.empty.is_some() {
                continue;
            }
            let shown = legend_labels(p);
            for s in p.series.iter().filter(|s| !s.label.is_empty()) {
                let drawn = s.points.iter().any(|q| q.y.is_finite() && q.x.is_finite());
                if !drawn {
                    assert!(!shown.contains(&s.label), "{}: {}", f.name, s.label);
                }
            }
            for l in &shown {
                let first = l.split("_{").next().unwrap_or(l);
                assert!(
                    svg.contains(first),
                    "{}: legend label {l:?} not in the SVG",
                    f.name
                );
            }
        }
    }
}

/// Mean row of the dark pixels of a PNG (text is black on white).
#[cfg(feature = "png-from-svg")]
fn ink_centroid_y(png: &[u8]) -> f64 {
    let img = image::load_from_memory(png).expect("png").to_rgb8();
    let (mut sum, mut n) = (0.0, 0.0);
    for (_, y, p) in img.enumerate_pixels() {
        if p.0.iter().all(|&c| c < 128) {
            sum += f64::from(y);
            n += 1.0;
        }
    }
    assert!(n > 0.0, "no text was rasterised");
    sum / n
}

#[cfg(feature = "png-from-svg")]
fn text_svg(content: &str) -> String {
    format!(
        "<svg width=\"120\" height=\"60\" viewBox=\"0 0 120 60\" xmlns=\"http://www.w3.org/2000/svg\">\
         <rect width=\"120\" height=\"60\" fill=\"#FFFFFF\"/>\
         <text x=\"20\" y=\"45\" font-family=\"sans-serif\" font-size=\"32\" fill=\"#000000\">{content}</text></svg>"
    )
}

#[cfg(feature = "png-from-svg")]
#[test]
fn png_text_is_the_svg_text_rasterised() {
    // The PNG is the SVG rasterised: same glyphs by construction.
    let f = figures::all(&synthetic::campaign()).remove(0);
    let svg = f.to_svg().expect("svg");
    assert_eq!(rasterise(&svg).expect("raster"), f.to_png().expect("png"));
    // A decimal point sits on the baseline, a middle dot half a digit up
    // (the old bitmap path drew `0.81` as `0·81`): the ink of "." is lower
    // (larger y) than that of "·" by several pixels at 32 px.
    let period = ink_centroid_y(&rasterise(&text_svg(".")).expect("raster"));
    let middot = ink_centroid_y(&rasterise(&text_svg("·")).expect("raster"));
    assert!(
        period > middot + 5.0,
        "period at y = {period}, middle dot at y = {middot}"
    );
    // The embedded font is found with no system fonts: a word has ink.
    assert!(ink(&rasterise(&text_svg("0.81")).expect("raster")) > 0.01);
    // A superscript is raised: "x^{2}" puts the 2 higher than "x2".
    let sup = jamming::report::plot::markup(&text_svg("x^{2}"));
    assert!(sup.contains("<tspan") && sup.contains("dy="), "{sup}");
    let raised = ink_centroid_y(&rasterise(&sup).expect("raster"));
    let flat = ink_centroid_y(&rasterise(&text_svg("x2")).expect("raster"));
    assert!(
        raised < flat - 2.0,
        "superscript centroid {raised} vs inline {flat}"
    );
}

#[test]
fn banner_and_table1_say_what_this_run_is() {
    let input = synthetic::campaign();
    let out = render(&input).expect("render");
    let get = |name: &str| {
        String::from_utf8(
            out.iter()
                .find(|o| o.path == Path::new(name))
                .expect(name)
                .bytes
                .clone(),
        )
        .expect("utf8")
    };
    let (html, md) = (get("index.html"), get("report.md"));
    let v = verdict::verdicts(&input);
    let t1 = v
        .iter()
        .find(|v| v.analysis == "Table I")
        .expect("Table I verdict");
    assert_eq!(
        t1.text,
        "provisional — no window judged stable by the audit"
    );
    for page in [&html, &md] {
        assert!(page.contains("What this run is"));
        assert!(page.contains("provisional — no window judged stable by the audit"));
        assert!(page.contains("Departures from the paper"));
        assert!(
            page.contains("Fit φ window 0.82–0.86 (paper: 0.838–0.846)"),
            "φ window"
        );
        assert!(page.contains("N = 1024 (paper: 262144)"));
        // Table I's own status and reason columns.
        assert!(page.contains(">reason<") || page.contains("| reason |"));
    }
    for dep in [
        "Hard-core points up to I<sub>max</sub> = 0.1 (paper: I ≤ 10⁻²)",
        "μ(γ̇) at φ<sub>J</sub>:",
    ] {
        assert!(html.contains(dep), "{dep} in the HTML banner");
    }
    let banner = &html[html.find("id=\"banner\"").expect("banner")..];
    let banner = &banner[..banner.find("</section>").expect("end of banner")];
    assert!(banner.contains("<code>synthetic</code>"), "{banner}");
    assert!(!banner.contains('`'), "no literal backticks: {banner}");
    assert!(!banner.contains("_{"), "no raw markup: {banner}");
    assert!(html.find("What this run is") < html.find("Table I: critical parameters"));
    assert!(
        v.iter()
            .any(|v| v.analysis == "plain fits" && v.text.contains("implausible"))
    );
}

#[test]
fn bitmap_labels_use_unicode_scripts_where_they_exist() {
    use jamming::report::plot::unicode_scripts;
    assert_eq!(unicode_scripts("τ_{e}⁻¹"), "τₑ⁻¹");
    assert_eq!(unicode_scripts("γ̇_{max}"), "γ̇ₘₐₓ");
    assert_eq!(
        unicode_scripts("χ²_{dof}"),
        "χ²_(dof)",
        "no subscript d in Unicode"
    );
    assert_eq!(unicode_scripts("p/γ̇^{q}"), "p/γ̇^q");
    assert_eq!(unicode_scripts("φ_{J}"), "φ_J");
    assert_eq!(unicode_scripts("x^{2}"), "x²");
}
