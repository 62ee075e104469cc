//! Engine throughput without the CLI: `cargo bench -p jamming-sim -- N STEPS
//! [WARMUP]` (defaults 4096, 2000, WARMUP = STEPS) at φ = 0.8434, γ̇ = 1e-4,
//! on the current rayon pool (`RAYON_NUM_THREADS`).
//!
//! `-- N STEPS WARMUP ab=1,1t,2 [rounds=9]` instead compares set-ups in one
//! process, each its own run of the same start, timed in interleaved rounds
//! of STEPS (the order rotating), and prints each one's median rate and its
//! median per-round ratio to the first: on a shared machine, neighbouring
//! rounds see the same load, so the ratio is steadier than rates taken
//! minutes apart. A set-up is a thread count, with `t` on the team's path
//! even on one thread (`1t`: what the team's path costs a thread against
//! the one-thread walk `1`), or `KxT`: K independent runs of N/K particles
//! at once, T threads each (`2x1`: the ceiling of any split over two
//! threads, see `interleaved`).

use std::time::Instant;

use jamming_sim::{Init, Length, Model, RunSpec, Simulation, StatePoint};

fn main() {
    // As the `jamming` binary does (see its `fixed_mmap_threshold`): large
    // buffers from the OS and back, so the resident memory is the live heap's.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: sets an allocator parameter before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 * 1024);
    }
    let raw: Vec<String> = std::env::args().skip(1).collect();
    let args: Vec<u64> = raw.iter().filter_map(|a| a.parse().ok()).collect();
    let opt = |key: &str| {
        raw.iter()
            .find_map(|a| a.strip_prefix(key).map(str::to_owned))
    };
    let n = args.first().copied().unwrap_or(4096) as usize;
    let steps = args.get(1).copied().unwrap_or(2000);
    let warmup = args.get(2).copied().unwrap_or(steps);
    if let Some(setups) = opt("ab=") {
        let rounds = opt("rounds=").and_then(|r| r.parse().ok()).unwrap_or(9);
        return interleaved(n, steps, warmup, &setups, rounds);
    }
    let mut sim = match Simulation::new(spec(n, warmup + 5 * steps)) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    eprintln!("after new: {}", rss());
    sim.advance(warmup);
    eprintln!("after warm-up: {}", rss());
    let heap = sim.heap_bytes();
    let total: usize = heap.iter().map(|h| h.1).sum();
    for (what, bytes) in &heap {
        eprintln!("  {what:>20}: {:6.1} B/particle", *bytes as f64 / n as f64);
    }
    eprintln!(
        "  {:>20}: {:6.1} B/particle",
        "engine heap",
        total as f64 / n as f64
    );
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
        timed_segment(&mut sim, steps);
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
    println!("state {:016x}", state_hash(&sim));
}

/// One timed segment, never inlined, so that a profiler can collect the
/// timed steps alone: `valgrind --tool=callgrind
/// --toggle-collect='*timed_segment*'` leaves the start and the warm-up
/// out.
#[inline(never)]
fn timed_segment(sim: &mut Simulation, steps: u64) {
    sim.advance(steps);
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

/// The bench's run: N particles at φ = 0.8434, γ̇ = 1e-4 from a random
/// start, `steps` long.
fn spec(n: usize, steps: u64) -> RunSpec {
    RunSpec::new(
        Model::default(),
        StatePoint {
            n,
            phi: 0.8434,
            gdot: 1e-4,
        },
        Init::Random { seed: 1 },
        Length::Steps(steps),
    )
}

/// The `ab=` mode (see the crate doc): set-ups like `1`, `1t`, `2`, and
/// `2x1`: two independent one-thread runs of N/2 particles each, at once on
/// two threads, timed until both are done (the same particles in all as
/// one run of N). That is the most any split of the run over two threads
/// could reach on this machine (its memory and shared caches, the other
/// tenants), with no synchronisation and no pair computed twice: the
/// ceiling the team's `2` is to be judged against.
fn interleaved(n: usize, steps: u64, warmup: u64, setups: &str, rounds: usize) {
    let mut runs = Vec::new();
    for name in setups.split(',') {
        let (copies, threads) = match name.split_once('x') {
            Some((k, t)) => (
                k.parse::<usize>().ok(),
                t.trim_end_matches('t').parse::<usize>().ok(),
            ),
            None => (Some(1), name.trim_end_matches('t').parse::<usize>().ok()),
        };
        let (Some(copies @ 1..), Some(threads @ 1..)) = (copies, threads) else {
            eprintln!("ab=: {name:?} is not a thread count (with an optional t) nor KxT");
            return;
        };
        let mut parts = Vec::new();
        for _ in 0..copies {
            let pool = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("ab=: no pool of {threads}: {e}");
                    return;
                }
            };
            let mut sim = match Simulation::new(spec(n / copies, warmup + rounds as u64 * steps)) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("{e}");
                    return;
                }
            };
            sim.team_path_always(name.ends_with('t'));
            pool.install(|| sim.advance(warmup));
            parts.push((pool, sim));
        }
        runs.push((name, n / copies * copies, parts, Vec::new()));
    }
    let k = runs.len();
    for r in 0..rounds {
        for q in 0..k {
            let (_, particles, parts, rates) = &mut runs[(q + r) % k];
            let t = Instant::now();
            std::thread::scope(|sc| {
                for (pool, sim) in parts.iter_mut() {
                    sc.spawn(move || pool.install(|| sim.advance(steps)));
                }
            });
            rates.push(*particles as f64 * steps as f64 / t.elapsed().as_secs_f64() / 1e6);
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!("N={n}, {rounds} interleaved rounds of {steps} steps after {warmup}:");
    for (name, _, parts, rates) in &runs {
        let ratios = rates.iter().zip(&runs[0].3).map(|(a, b)| a / b).collect();
        let (lo, hi) = rates
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, h), &r| (l.min(r), h.max(r)));
        println!(
            "{name:>5}: median {:.2} M particle-steps/s ({lo:.2}-{hi:.2}), median ratio to {} {:.3}, state {:016x}",
            median(rates.clone()),
            runs[0].0,
            median(ratios),
            state_hash(&parts[0].1)
        );
    }
}

/// FNV-1a over every coordinate's bits, so that set-ups and builds of the
/// engine can be checked to compute the same run.
fn state_hash(sim: &Simulation) -> u64 {
    let c = sim.configuration();
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for v in c.x.iter().chain(&c.y).chain(&c.vx).chain(&c.vy) {
        h = (h ^ v.to_bits()).wrapping_mul(0x100_0000_01b3);
    }
    h
}
