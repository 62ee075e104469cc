//! Engine throughput without the CLI: `cargo bench -p jamming-sim -- N STEPS`
//! (defaults 4096, 2000) at φ = 0.8434, γ̇ = 1e-4, after a warm-up of the
//! same length, on the current rayon pool (`RAYON_NUM_THREADS`).

use std::time::Instant;

use jamming_sim::{Init, Length, Model, RunSpec, Simulation, StatePoint};

fn main() {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let n = args.first().copied().unwrap_or(4096) as usize;
    let steps = args.get(1).copied().unwrap_or(2000);
    let spec = RunSpec::new(
        Model::default(),
        StatePoint {
            n,
            phi: 0.8434,
            gdot: 1e-4,
        },
        Init::Random { seed: 1 },
        Length::Steps(6 * steps),
    );
    let mut sim = match Simulation::new(spec) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    eprintln!("after new: {}", rss());
    sim.advance(steps);
    eprintln!("after warm-up: {}", rss());
    let b0 = sim.list_builds();
    let ck = sim.checkpoint();
    eprintln!(
        "neighbours per particle {:.2}, contacts per particle {:.2}",
        ck.list_j.len() as f64 / n as f64,
        sim.check_forces(false).sums.contacts as f64 / n as f64
    );
    // Best of five segments: the machine is shared, and contention only
    // ever slows a segment down.
    let (mut s, mut cpu, mut idle) = (f64::INFINITY, f64::INFINITY, 0.0);
    for _ in 0..5 {
        let (t, c, i) = (Instant::now(), cpu_seconds(), jamming_sim::idle_seconds());
        sim.advance(steps);
        let w = t.elapsed().as_secs_f64();
        if w < s {
            idle = (jamming_sim::idle_seconds() - i) / (w * rayon::current_num_threads() as f64);
        }
        s = s.min(w);
        cpu = cpu.min(cpu_seconds() - c);
    }
    println!("team idle {:.1} % of thread time", 100.0 * idle);
    let ps = n as f64 * steps as f64;
    println!(
        "N={n} steps={steps} threads={}: {:.2} M particle-steps/s wall, {:.2} M per CPU-second, {} list builds",
        rayon::current_num_threads(),
        ps / s / 1e6,
        ps / cpu / 1e6,
        sim.list_builds() - b0
    );
    // The state's bits, so that two builds of the engine can be checked
    // to compute the same run (FNV-1a over every coordinate's bits).
    let c = sim.configuration();
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for v in c.x.iter().chain(&c.y).chain(&c.vx).chain(&c.vy) {
        h = (h ^ v.to_bits()).wrapping_mul(0x100_0000_01b3);
    }
    println!("state {h:016x}");
}

/// CPU seconds used so far by all threads of this process, exited ones
/// included (the engine's thread team is spawned per stretch of steps, so
/// summing the live threads in /proc would miss most of its time).
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return 0.0;
    }
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(ru.ru_utime) + t(ru.ru_stime)
}

fn rss() -> String {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .filter(|l| l.starts_with("VmRSS") || l.starts_with("VmHWM"))
        .collect::<Vec<_>>()
        .join(" ")
}
