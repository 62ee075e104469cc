//! The report: every figure of the paper exists as a valid, non-empty SVG and
//! PNG, index.html references each, a rewrite is byte-identical, missing data
//! become "no data" panels, and a real browser loads every image.

use std::path::{Path, PathBuf};
use std::process::Command;

use jamming::report::figures::NAMES;
use jamming::report::{ReportInput, render, synthetic, write_all};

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
    };
    jam(&["run", "--preset", "smoke"]);
    jam(&["report", "--preset", "smoke"]);
    check_report_dir(&reports);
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
        assert_eq!(total, NAMES.len());
        assert_eq!(
            loaded, total,
            "only {loaded} of {total} images loaded in Chromium"
        );
    }
}
