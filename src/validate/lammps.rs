//! LAMMPS' side of the comparison: its data file and variables from one of
//! our starting configurations, its dump parsed, the elastic stress of a
//! dumped frame measured with our own ruler, and its series.

use super::*;

/// LAMMPS `read_data` text for configuration `c` (atom_style sphere; type 1
/// the small, type 2 the big disks; lab velocities as they are).
#[must_use]
pub fn lammps_data(c: &Configuration) -> String {
    let d_small = c.d.iter().copied().fold(f64::INFINITY, f64::min);
    let mut s = String::new();
    let _ = writeln!(s, "jamming validate start configuration\n");
    let _ = writeln!(s, "{} atoms\n2 atom types\n", c.len());
    let _ = writeln!(s, "0 {:?} xlo xhi", c.l);
    let _ = writeln!(s, "0 {:?} ylo yhi", c.l);
    let _ = writeln!(s, "-0.5 0.5 zlo zhi");
    let _ = writeln!(s, "0 0 0 xy xz yz\n");
    let _ = writeln!(s, "Atoms # sphere\n");
    for i in 0..c.len() {
        let t = if c.d[i] > d_small { 2 } else { 1 };
        // Density is irrelevant: in.shear sets the masses per type.
        let _ = writeln!(
            s,
            "{} {t} {:?} 1 {:?} {:?} 0",
            i + 1,
            c.d[i],
            c.x[i],
            c.y[i]
        );
    }
    let _ = writeln!(s, "\nVelocities\n");
    for i in 0..c.len() {
        let _ = writeln!(s, "{} {:?} {:?} 0 0 0 0", i + 1, c.vx[i], c.vy[i]);
    }
    s
}

/// The `-var` arguments of `in.shear` for one run (the caller adds DATA
/// and DUMP, the file names).
#[must_use]
pub fn lammps_vars(spec: &Spec, c: &Configuration, dt: f64) -> Vec<(String, String)> {
    let m = model(dt);
    let d_small = c.d.iter().copied().fold(f64::INFINITY, f64::min);
    let d_big = d_small * m.size_ratio;
    let kn = |a: f64, b: f64| {
        let dij = 0.5 * (a + b);
        1.0 / (dij * dij)
    };
    let steps = spec.steps(dt);
    [
        ("GDOT", format!("{:?}", spec.gdot)),
        ("NSTEPS", steps.to_string()),
        ("DT", format!("{dt:?}")),
        ("KN11", format!("{:?}", kn(d_small, d_small))),
        ("KN12", format!("{:?}", kn(d_small, d_big))),
        ("KN22", format!("{:?}", kn(d_big, d_big))),
        ("KD", format!("{:?}", 1.0 / m.q)),
        ("SKIN", "0.3".to_string()),
        ("DUMPEVERY", spec.sample_steps(dt).to_string()),
        ("THERMO", steps.max(1).to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// One frame of an `id x y` custom dump of a triclinic box.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub step: u64,
    /// Box side (x and y).
    pub l: f64,
    /// Tilt xy: the image above is displaced by it along x.
    pub xy: f64,
    /// Positions by atom id − 1.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
}

/// Why a dump could not be read.
#[derive(Debug, thiserror::Error)]
#[error("LAMMPS dump, line {line}: {reason}")]
pub struct DumpError {
    pub line: usize,
    pub reason: String,
}

/// Parses a LAMMPS custom dump (`id x y`, triclinic box).
pub fn parse_dump(text: &str) -> Result<Vec<Frame>, DumpError> {
    let lines: Vec<&str> = text.lines().collect();
    let err = |line: usize, reason: &str| DumpError {
        line: line + 1,
        reason: reason.to_string(),
    };
    let num = |i: usize, s: &str| -> Result<f64, DumpError> {
        s.parse::<f64>().map_err(|e| err(i, &format!("`{s}`: {e}")))
    };
    let mut frames = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if lines[i].trim().is_empty() {
            i += 1;
            continue;
        }
        if lines[i].trim() != "ITEM: TIMESTEP" || i + 9 > lines.len() {
            return Err(err(i, "expected `ITEM: TIMESTEP` and a full header"));
        }
        let step: u64 = lines[i + 1]
            .trim()
            .parse()
            .map_err(|_| err(i + 1, "bad timestep"))?;
        let n: usize = lines[i + 3]
            .trim()
            .parse()
            .map_err(|_| err(i + 3, "bad number of atoms"))?;
        if !lines[i + 4].starts_with("ITEM: BOX BOUNDS xy") {
            return Err(err(
                i + 4,
                "expected a triclinic box (`BOX BOUNDS xy xz yz`)",
            ));
        }
        let bx: Vec<&str> = lines[i + 5].split_whitespace().collect();
        let by: Vec<&str> = lines[i + 6].split_whitespace().collect();
        if bx.len() < 3 || by.len() < 2 {
            return Err(err(i + 5, "box bounds need `lo hi tilt`"));
        }
        let xy = num(i + 5, bx[2])?;
        // Bounding box of a tilted cell: xlo_bound = xlo + min(0, xy).
        let (xlob, xhib) = (num(i + 5, bx[0])?, num(i + 5, bx[1])?);
        let (xlo, xhi) = (xlob - xy.min(0.0), xhib - xy.max(0.0));
        let (ylo, yhi) = (num(i + 6, by[0])?, num(i + 6, by[1])?);
        let l = xhi - xlo;
        if ((yhi - ylo) - l).abs() > 1e-9 * l {
            return Err(err(i + 6, "box is not square"));
        }
        if lines[i + 8].split_whitespace().collect::<Vec<_>>() != ["ITEM:", "ATOMS", "id", "x", "y"]
        {
            return Err(err(i + 8, "expected `ITEM: ATOMS id x y`"));
        }
        if i + 9 + n > lines.len() {
            return Err(err(lines.len(), "truncated frame"));
        }
        let (mut x, mut y) = (vec![f64::NAN; n], vec![f64::NAN; n]);
        for k in 0..n {
            let li = i + 9 + k;
            let f: Vec<&str> = lines[li].split_whitespace().collect();
            if f.len() != 3 {
                return Err(err(li, "expected `id x y`"));
            }
            let id: usize = f[0].parse().map_err(|_| err(li, "bad id"))?;
            if id == 0 || id > n {
                return Err(err(li, "id out of range"));
            }
            x[id - 1] = num(li, f[1])? - xlo;
            y[id - 1] = num(li, f[2])? - ylo;
        }
        frames.push(Frame { step, l, xy, x, y });
        i += 9 + n;
    }
    Ok(frames)
}

/// Elastic p = (p_xx + p_yy)/2 and σ = −p_xy of a frame, harmonic contacts
/// V = (k_e/2)(1 − r/d_ij)², over all pairs (brute force, independent of
/// the engine's neighbour lists), minimum image in the tilted cell.
#[must_use]
pub fn frame_stress(f: &Frame, d: &[f64]) -> (f64, f64) {
    let n = f.x.len();
    let l = f.l;
    let h = 0.5 * l;
    let offset = f.xy.rem_euclid(l);
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        for j in i + 1..n {
            let mut dy = f.y[i] - f.y[j];
            let mut dx = f.x[i] - f.x[j];
            if dy > h {
                dy -= l;
                dx -= offset;
            } else if dy < -h {
                dy += l;
                dx += offset;
            }
            dx -= l * (dx / l).round();
            let dij = 0.5 * (d[i] + d[j]);
            let r2 = dx * dx + dy * dy;
            if r2 >= dij * dij {
                continue;
            }
            let r = r2.sqrt();
            // Force on i along r̂ = (dx, dy)/r: (k_e/d_ij)(1 − r/d_ij).
            let fr = (1.0 - r / dij) / dij / r;
            sxx += fr * dx * dx;
            syy += fr * dy * dy;
            sxy += fr * dx * dy;
        }
    }
    let a = l * l;
    (0.5 * (sxx + syy) / a, -sxy / a)
}

/// The kept series of a LAMMPS run from its frames (frame 0 is the start).
#[must_use]
pub fn lammps_series(spec: &Spec, frames: &[Frame], d: &[f64]) -> Series2 {
    let total = frames.last().map_or(0, |f| f.step) as f64;
    let mut out = Series2::default();
    for f in frames.iter().filter(|f| f.step > 0) {
        if (f.step as f64) < spec.trim * total {
            continue;
        }
        let (p, s) = frame_stress(f, d);
        out.p.push(p);
        out.sigma.push(s);
    }
    out
}
