//! The on-disk checkpoint of a simulation: a little-endian binary record of
//! [`jamming_sim::Checkpoint`] plus a `run` tag (what the writer says the run
//! is, e.g. a store key or a hash of the CLI arguments), closed by a blake3
//! hash of everything before it so a damaged file is refused, never resumed.
//! Bump [`CHECKPOINT_VERSION`] when the layout changes.

use std::path::Path;

use jamming_sim::{Checkpoint, TimeSeries};

use super::atomic::write_atomic;

/// Layout version, part of the magic.
pub const CHECKPOINT_VERSION: u32 = 1;
const MAGIC: &[u8; 8] = b"JAMCKPT\0";

/// Errors reading or writing a checkpoint; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot read checkpoint {path}: {source}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write checkpoint {path}: {source}")]
    Write {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("checkpoint {path} is unusable: {reason}")]
    Corrupt { path: String, reason: String },
}

struct Out(Vec<u8>);

impl Out {
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.f64(*x);
        }
    }
    fn u32s(&mut self, v: &[u32]) {
        self.u64(v.len() as u64);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    fn u64s(&mut self, v: &[u64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.u64(*x);
        }
    }
}

struct In<'a> {
    b: &'a [u8],
    at: usize,
}

impl In<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.b.len())
            .ok_or("truncated")?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u64(&mut self) -> Result<u64, String> {
        let s = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_le_bytes(a))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn len(&mut self, elem: usize) -> Result<usize, String> {
        let n = self.u64()? as usize;
        if n.checked_mul(elem)
            .is_none_or(|bytes| bytes > self.b.len() - self.at)
        {
            return Err("array longer than the file".into());
        }
        Ok(n)
    }
    fn f64s(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    fn u64s(&mut self) -> Result<Vec<u64>, String> {
        let n = self.len(8)?;
        (0..n).map(|_| self.u64()).collect()
    }
    fn u32s(&mut self) -> Result<Vec<u32>, String> {
        let n = self.len(4)?;
        let s = self.take(4 * n)?;
        Ok(s.chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }
}

/// Encodes a checkpoint with its `run` tag.
#[must_use]
pub fn encode(ck: &Checkpoint, run: &str) -> Vec<u8> {
    let mut o = Out(Vec::with_capacity(120 * ck.x.len() + 1024));
    o.0.extend_from_slice(MAGIC);
    o.u64(u64::from(CHECKPOINT_VERSION));
    o.u64(run.len() as u64);
    o.0.extend_from_slice(run.as_bytes());
    o.u64(ck.n);
    for v in [
        ck.phi,
        ck.gdot,
        ck.alpha,
        ck.q,
        ck.size_ratio,
        ck.dt,
        ck.l,
        ck.strain0,
    ] {
        o.f64(v);
    }
    for v in [
        ck.total_steps,
        ck.sample_interval,
        ck.step,
        ck.build_step,
        ck.builds,
    ] {
        o.u64(v);
    }
    for v in [
        &ck.x, &ck.y, &ck.vx, &ck.vy, &ck.ax, &ck.ay, &ck.ux, &ck.uy, &ck.d,
    ] {
        o.f64s(v);
    }
    o.u32s(&ck.id);
    o.u32s(&ck.list_start);
    o.u32s(&ck.list_j);
    o.u64s(&ck.samples.step);
    for (_, col) in ck.samples.float_columns() {
        o.f64s(col);
    }
    let hash = blake3::hash(&o.0);
    o.0.extend_from_slice(hash.as_bytes());
    o.0
}

/// Decodes bytes written by [`encode`]: the checkpoint and its `run` tag.
pub fn decode(bytes: &[u8], path: &str) -> Result<(Checkpoint, String), CheckpointError> {
    let corrupt = |reason: String| CheckpointError::Corrupt {
        path: path.to_string(),
        reason,
    };
    if bytes.len() < MAGIC.len() + 8 + 32 || &bytes[..MAGIC.len()] != MAGIC {
        return Err(corrupt("not a jamming checkpoint".into()));
    }
    let (body, hash) = bytes.split_at(bytes.len() - 32);
    if blake3::hash(body).as_bytes() != hash {
        return Err(corrupt(
            "content hash mismatch (damaged or truncated file)".into(),
        ));
    }
    let mut r = In {
        b: body,
        at: MAGIC.len(),
    };
    let inner = |r: &mut In<'_>| -> Result<(Checkpoint, String), String> {
        let version = r.u64()?;
        if version != u64::from(CHECKPOINT_VERSION) {
            return Err(format!(
                "layout version {version}, this program reads {CHECKPOINT_VERSION}"
            ));
        }
        let tn = r.len(1)?;
        let run = String::from_utf8(r.take(tn)?.to_vec()).map_err(|_| "run tag is not UTF-8")?;
        let mut ck = Checkpoint {
            n: r.u64()?,
            ..Checkpoint::default()
        };
        for v in [
            &mut ck.phi,
            &mut ck.gdot,
            &mut ck.alpha,
            &mut ck.q,
            &mut ck.size_ratio,
            &mut ck.dt,
            &mut ck.l,
            &mut ck.strain0,
        ] {
            *v = r.f64()?;
        }
        for v in [
            &mut ck.total_steps,
            &mut ck.sample_interval,
            &mut ck.step,
            &mut ck.build_step,
            &mut ck.builds,
        ] {
            *v = r.u64()?;
        }
        for v in [
            &mut ck.x, &mut ck.y, &mut ck.vx, &mut ck.vy, &mut ck.ax, &mut ck.ay, &mut ck.ux,
            &mut ck.uy, &mut ck.d,
        ] {
            *v = r.f64s()?;
        }
        ck.id = r.u32s()?;
        ck.list_start = r.u32s()?;
        ck.list_j = r.u32s()?;
        let mut samples = TimeSeries {
            step: r.u64s()?,
            ..TimeSeries::default()
        };
        for col in samples.float_columns_mut() {
            *col = r.f64s()?;
        }
        ck.samples = samples;
        if r.at != r.b.len() {
            return Err("trailing bytes".into());
        }
        Ok((ck, run))
    };
    inner(&mut r).map_err(corrupt)
}

/// Writes a checkpoint file atomically.
pub fn write(path: &Path, ck: &Checkpoint, run: &str) -> Result<(), CheckpointError> {
    write_atomic(path, &encode(ck, run)).map_err(|source| CheckpointError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// Reads a checkpoint file; `Ok(None)` when there is none.
pub fn read(path: &Path) -> Result<Option<(Checkpoint, String)>, CheckpointError> {
    match std::fs::read(path) {
        Ok(b) => decode(&b, &path.display().to_string()).map(Some),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(CheckpointError::Read {
            path: path.display().to_string(),
            source,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use jamming_sim::{Init, Length, Model, RunSpec, Simulation, StatePoint};

    #[test]
    fn round_trip_and_damage_detection() {
        let spec = RunSpec::new(
            Model::default(),
            StatePoint {
                n: 64,
                phi: 0.8,
                gdot: 1e-2,
            },
            Init::Random { seed: 3 },
            Length::Steps(300),
        );
        let mut sim = Simulation::new(spec).expect("valid");
        sim.advance(150);
        let ck = sim.checkpoint();
        let bytes = encode(&ck, "run-a");
        let (back, run) = decode(&bytes, "mem").expect("decode");
        assert_eq!(run, "run-a");
        assert!(back == ck, "checkpoint changed in the round trip");
        let mut bad = bytes.clone();
        bad[200] ^= 1;
        assert!(
            decode(&bad, "mem")
                .expect_err("flipped bit")
                .to_string()
                .contains("hash")
        );
        assert!(decode(&bytes[..bytes.len() - 5], "mem").is_err());
    }
}
