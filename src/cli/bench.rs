//! `jamming bench`: engine throughput (particle-steps per second, wall and
//! CPU) and peak resident memory at several N, with one thread and with all
//! threads, at φ = 0.8434, γ̇ = 1e-4 after a warm-up from a random start.
//! After the table, the cost per particle-step (CPU and wall ns) at each
//! N and thread count, and each N's over the smallest N's.
//! Compare programs by CPU seconds of runs of two lengths so start-up
//! cancels; this machine may be shared, so each timing is the best of a few
//! repeats. Per N it also prints the share of the list's pairs that cross a
//! block boundary (`cross %`), the share of the 1-thread wall time spent
//! in serial sections (`serial %`, the Amdahl ceiling of strong scaling)
//! and, with several threads, the share of the team's thread time spent
//! waiting at a phase's end (`idle %`).
//! Each N's 1-thread rate and serial share go to `<store>/bench.json`, which
//! the Slurm dry run prices each chain with (the nearest N); `--config`
//! (and `--preset`) measures exactly the N of a campaign.
//!
//! `--interleave` measures the cost's scaling with N on one thread in
//! alternating rounds, so that the host's drift in speed cancels from the
//! ratios.
//!
//! `--under-load` measures what a busy machine does to the thread team: it
//! starts busy processes of its own (bounded in time, ended by their PIDs)
//! and compares 1 thread with all threads, interleaved, median of repeats.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use jamming::sim::{Init, Length, Model, RunSpec, Simulation, StatePoint};

use super::Global;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// System sizes, comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1024,4096,16384,65536,262144"
    )]
    pub sizes: Vec<usize>,
    /// Measure the N values of this campaign file instead of `--sizes`
    /// (each distinct N once), so `run --executor slurm --dry-run` prices
    /// every chain at its own N.
    #[arg(long, conflicts_with = "sizes")]
    pub config: Option<PathBuf>,
    /// With `--config`: the preset (default as for `jamming run`).
    #[arg(long, requires = "config")]
    pub preset: Option<String>,
    /// Thread counts to measure each N with, comma separated (default: 1
    /// and the pool's, `--threads`, at most the cores). `bench.json`
    /// records each N's 1-thread rate, so 1 should be among them.
    #[arg(long, value_delimiter = ',')]
    pub thread_counts: Vec<usize>,
    /// Timed steps per repeat (at least: see `--min-cpu-seconds`).
    #[arg(long, default_value_t = 1000)]
    pub steps: u64,
    /// Shortest CPU time a timed repeat may take: a span shorter than this
    /// is repeated with more steps until it is long enough, so that the
    /// CPU clock's tick (a few ms) cannot misread it, however fast the
    /// host. 0 times exactly `--steps`.
    #[arg(long, default_value_t = 0.25)]
    pub min_cpu_seconds: f64,
    /// Warm-up steps before timing. From the random start the particles
    /// relax and the list is rebuilt every few steps; by strain 0.1 (10 000
    /// steps at the default rate) rebuilds are ~10× rarer, as in production.
    #[arg(long, default_value_t = 10000)]
    pub warmup: u64,
    /// Timed repeats; the best one is reported.
    #[arg(long, default_value_t = 3)]
    pub repeats: u64,
    /// Packing fraction.
    #[arg(long, default_value_t = 0.8434)]
    pub phi: f64,
    /// Shear rate.
    #[arg(long, default_value_t = 1e-4)]
    pub gdot: f64,
    /// Do not record the result in `<store>/bench.json` (which `run
    /// --dry-run` prices campaigns with).
    #[arg(long)]
    pub no_record: bool,
    /// Compare 1 thread and all threads on a machine made busy by
    /// `--load` processes this command starts (and ends) itself; nothing is
    /// recorded. Each of `--repeats` rounds times both, in alternating order.
    #[arg(long)]
    pub under_load: bool,
    /// Time the sizes' 1-thread runs in alternating rounds instead of one N
    /// after the other, and report each N's cost over the smallest N's per
    /// round: the median and range over `--repeats` rounds. The host's speed
    /// drifts (shared machines, by ±15 % over minutes here); back-to-back
    /// rounds see the same machine, one N's repeats after another's do not.
    /// Every N's simulation is held at once; nothing is recorded.
    #[arg(long, conflicts_with = "under_load")]
    pub interleave: bool,
    /// Busy processes for `--under-load` (default: one per core).
    #[arg(long)]
    pub load: Option<usize>,
    /// Internal: spin for this many seconds and exit (the busy process of
    /// `--under-load`).
    #[arg(long, hide = true)]
    pub burn: Option<f64>,
}

/// `--config` named a campaign without simulations.
#[derive(Debug, thiserror::Error)]
#[error(
    "{path}: the campaign has no simulations (its averages come from `[source]`): no N to measure; use --sizes"
)]
struct NoSizes {
    path: String,
}

/// The distinct N of the campaign of `path` (and `preset`), smallest first.
fn campaign_sizes(path: &std::path::Path, preset: Option<&str>) -> anyhow::Result<Vec<usize>> {
    let config = super::common::load(path, preset)?;
    let mut sizes: Vec<usize> = config
        .chains
        .iter()
        .map(|c| usize::try_from(c.n).unwrap_or(usize::MAX))
        .collect();
    sizes.sort_unstable();
    sizes.dedup();
    if sizes.is_empty() {
        return Err(super::common::bad(NoSizes {
            path: config.path.display().to_string(),
        }));
    }
    Ok(sizes)
}

/// What one (N, threads) measurement gives: the best repeat's wall and CPU
/// seconds, list builds, peak RSS (kB), the cross-pair share, the serial and
/// idle shares, and the steps each repeat timed.
struct Timed {
    wall: f64,
    cpu: f64,
    builds: u64,
    peak: u64,
    cross: f64,
    serial: f64,
    idle: f64,
    steps: u64,
}

/// `--threads` named 0.
#[derive(Debug, thiserror::Error)]
#[error("--thread-counts: 0 is not a thread count (give 1 or more)")]
struct ZeroThreads;

/// `--min-cpu-seconds` was negative or not a number.
#[derive(Debug, thiserror::Error)]
#[error("--min-cpu-seconds: {0} is not a number of seconds >= 0")]
struct BadMinSpan(f64);

/// Most steps a timed repeat is extended to (a guard against a clock that
/// never advances; ~1 day of steps at N = 1 on any current core).
const MAX_TIMED_STEPS: u64 = 1 << 40;

/// Steps for a timed span of at least `min_cpu` CPU seconds, from a span of
/// `steps` steps that used `cpu`: scaled up with 50 % to spare (the next span
/// need not be exactly proportional), at least doubled, at most
/// `MAX_TIMED_STEPS`. `None` when `cpu` already suffices.
fn extended_steps(steps: u64, cpu: f64, min_cpu: f64) -> Option<u64> {
    if cpu >= min_cpu || steps >= MAX_TIMED_STEPS {
        return None;
    }
    let factor = if cpu > 0.0 {
        (1.5 * min_cpu / cpu).max(2.0)
    } else {
        64.0
    };
    let next = (steps.max(1) as f64 * factor).ceil();
    Some(if next >= MAX_TIMED_STEPS as f64 {
        MAX_TIMED_STEPS
    } else {
        next as u64
    })
}

/// Shortest timed CPU span whose rate is recorded in `bench.json`: ten
/// scheduler ticks at HZ = 250, so tick granularity errs by ≤ 10 %.
const MIN_RECORDED_CPU_S: f64 = 0.04;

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

fn status_kb(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Resets VmHWM to the current RSS (Linux ≥ 4.0), so each size reports its
/// own peak.
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

pub fn run(global: &Global, mut args: Args) -> anyhow::Result<()> {
    if let Some(secs) = args.burn {
        burn(secs);
        return Ok(());
    }
    if let Some(path) = &args.config {
        args.sizes = campaign_sizes(path, args.preset.as_deref())?;
        outln!(
            "the N of {}: {}",
            path.display(),
            args.sizes
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if !(args.min_cpu_seconds.is_finite() && args.min_cpu_seconds >= 0.0) {
        return Err(super::common::bad(BadMinSpan(args.min_cpu_seconds)));
    }
    if args.under_load {
        return under_load(&args);
    }
    if args.interleave {
        return interleaved(&args);
    }
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    let all = rayon::current_num_threads()
        .max(1)
        .min(all.max(rayon::current_num_threads()));
    let mut thread_counts = vec![1];
    if all > 1 {
        thread_counts.push(all);
    }
    if !args.thread_counts.is_empty() {
        if args.thread_counts.contains(&0) {
            return Err(super::common::bad(ZeroThreads));
        }
        thread_counts.clone_from(&args.thread_counts);
    }
    outln!(
        "phi = {}, gdot = {}, warm-up {} steps, best of {} x {} steps",
        args.phi,
        args.gdot,
        args.warmup,
        args.repeats,
        args.steps
    );
    outln!(
        "{:>8} {:>7} {:>14} {:>14} {:>9} {:>12} {:>10} {:>8} {:>8} {:>7}",
        "N",
        "threads",
        "Mps/s (wall)",
        "Mps/s (CPU)",
        "builds",
        "peak RSS MB",
        "B/particle",
        "cross %",
        "serial %",
        "idle %"
    );
    // (N, particle-steps, CPU seconds, serial share) of each 1-thread run.
    let mut record: Vec<(usize, f64, f64, f64)> = Vec::new();
    // (threads, N, CPU and wall ns per particle-step) of every run.
    let mut costs: Vec<(usize, usize, f64, f64)> = Vec::new();
    for &n in &args.sizes {
        let mut base = 0.0;
        for &threads in &thread_counts {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()?;
            let rss0 = status_kb("VmRSS:").unwrap_or(0);
            reset_peak();
            let Timed {
                wall,
                cpu,
                builds,
                peak,
                cross,
                serial,
                idle,
                steps,
            } = pool.install(|| -> anyhow::Result<Timed> {
                // Unbounded: a repeat may be extended (`--min-cpu-seconds`).
                let mut sim = bench_sim(&args, n, u64::MAX / 2)?;
                sim.advance(args.warmup);
                let b0 = sim.list_builds();
                let (mut wall, mut cpu) = (f64::INFINITY, f64::INFINITY);
                // Serial and idle shares of the repeat with the best
                // wall time.
                let (mut serial, mut idle) = (0.0, 0.0);
                let mut steps = args.steps;
                let mut done = 0;
                while done < args.repeats {
                    let (t, c, s, i) = (
                        Instant::now(),
                        cpu_seconds(),
                        jamming::sim::serial_seconds(),
                        jamming::sim::idle_seconds(),
                    );
                    sim.advance(steps);
                    let w = t.elapsed().as_secs_f64();
                    let used = cpu_seconds() - c;
                    // Too short for the CPU clock: start the repeats
                    // again with more steps (this span was warm-up).
                    if let Some(more) = extended_steps(steps, used, args.min_cpu_seconds) {
                        steps = more;
                        (wall, cpu, done) = (f64::INFINITY, f64::INFINITY, 0);
                        continue;
                    }
                    done += 1;
                    if w < wall {
                        wall = w;
                        serial = (jamming::sim::serial_seconds() - s) / w.max(1e-12);
                        idle = (jamming::sim::idle_seconds() - i) / (w * threads as f64).max(1e-12);
                    }
                    cpu = cpu.min(used);
                }
                let peak = status_kb("VmHWM:").unwrap_or(0);
                let cross = sim.cross_fraction();
                let builds = sim.list_builds() - b0;
                Ok(Timed {
                    wall,
                    cpu,
                    builds,
                    peak,
                    cross,
                    serial,
                    idle,
                    steps,
                })
            })?;
            if steps != args.steps {
                outln!(
                    "  (N = {n}, {threads} thread(s): {} steps took under --min-cpu-seconds {}; timed {steps} steps a repeat)",
                    args.steps,
                    args.min_cpu_seconds
                );
            }
            let ps = n as f64 * steps as f64;
            let rate = ps / wall / 1e6;
            if threads == 1 {
                base = rate;
                record.retain(|(m, ..)| *m != n);
                record.push((n, ps, cpu, serial));
            }
            costs.push((threads, n, 1e9 * cpu / ps, 1e9 * wall / ps));
            let extra = (peak.saturating_sub(rss0)) as f64 * 1024.0 / n as f64;
            let speedup = if threads > 1 && base > 0.0 {
                format!("  ({:.2}x)", rate / base)
            } else {
                String::new()
            };
            let (serial, idle) = if threads == 1 {
                (format!("{:>8.2}", 100.0 * serial), format!("{:>7}", "-"))
            } else {
                (format!("{:>8}", "-"), format!("{:>7.1}", 100.0 * idle))
            };
            outln!(
                "{:>8} {:>7} {:>14.2} {:>14.2} {:>9} {:>12.1} {:>10.0} {:>8.1} {serial} {idle}{speedup}",
                n,
                threads,
                rate,
                ps / cpu.max(1e-9) / 1e6,
                builds,
                peak as f64 / 1024.0,
                extra,
                100.0 * cross,
            );
        }
    }
    for line in cost_lines(&costs) {
        outln!("{line}");
    }
    outln!(
        "B/particle: peak RSS above the RSS before the run, per particle. CPU rate: per CPU-second of all threads."
    );
    outln!(
        "cross %: list pairs across a block boundary (with several threads both blocks compute them). serial %: share of the 1-thread wall time in serial sections; strong scaling on p threads is at most 1/(s + (1-s)/p). idle %: share of the team's thread time spent waiting for a phase to open."
    );
    if !args.no_record {
        record_rates(global, &args, &mut record)?;
    }
    Ok(())
}

/// The cost per particle-step, one line per thread count: CPU and wall
/// nanoseconds at each N (in the order measured), and each N's CPU cost over
/// the smallest N's (the engine's scaling with N: 1.0 where a particle-step
/// costs the same at every N).
fn cost_lines(costs: &[(usize, usize, f64, f64)]) -> Vec<String> {
    let mut threads: Vec<usize> = costs.iter().map(|c| c.0).collect();
    threads.sort_unstable();
    threads.dedup();
    threads
        .into_iter()
        .map(|t| {
            let mine: Vec<_> = costs.iter().filter(|c| c.0 == t).collect();
            let base = mine.iter().min_by_key(|c| c.1).map(|c| (c.1, c.2));
            let cells: Vec<String> = mine
                .iter()
                .map(|&&(_, n, cpu, wall)| {
                    let ratio = match base {
                        Some((n0, c0)) if n0 != n && c0 > 0.0 => {
                            format!(", {:.2}x N = {n0}", cpu / c0)
                        }
                        _ => String::new(),
                    };
                    format!("N = {n}: {cpu:.1} CPU-ns ({wall:.1} wall{ratio})")
                })
                .collect();
            format!(
                "cost per particle-step, {t} thread{}: {}",
                if t == 1 { "" } else { "s" },
                cells.join("; ")
            )
        })
        .collect()
}

/// Writes the 1-thread rate of every N whose timed span the CPU clock can
/// resolve to `<store>/bench.json` (the largest such N also as the
/// top-level rate, which older readers and the local plan use).
fn record_rates(
    global: &Global,
    args: &Args,
    record: &mut [(usize, f64, f64, f64)],
) -> anyhow::Result<()> {
    record.sort_by_key(|r| r.0);
    let mut rates = Vec::new();
    for &(n, ps, cpu, serial) in record.iter() {
        // CPU time may be accounted at scheduler ticks (a few ms): a shorter
        // span can read as ~0 CPU seconds and an absurd rate, which would
        // price a campaign at nothing.
        if cpu < MIN_RECORDED_CPU_S {
            outln!(
                "bench.json: N = {n} skipped, its timed span used {cpu:.4} CPU-s (< {MIN_RECORDED_CPU_S} s): too short for the CPU clock; raise --steps or --min-cpu-seconds"
            );
            continue;
        }
        rates.push(jamming::store::BenchRate {
            n: n as u64,
            particle_steps_per_core_second: ps / cpu,
            serial_share: Some(serial),
        });
    }
    let Some(top) = rates.last().cloned() else {
        return Ok(());
    };
    let store = jamming::store::Store::open(&global.store);
    store.write_bench(&jamming::store::BenchRecord {
        particle_steps_per_core_second: top.particle_steps_per_core_second,
        n: top.n,
        phi: args.phi,
        gdot: args.gdot,
        program_version: String::new(),
        created_at: 0,
        serial_share: top.serial_share,
        rates: rates.clone(),
    })?;
    outln!(
        "bench.json: wrote {:.3e} particle-steps/CPU-s (1 thread, N = {}) to {}: `run --dry-run` prices with it{}",
        top.particle_steps_per_core_second,
        top.n,
        store.bench_path().display(),
        if rates.len() > 1 {
            format!(
                ", the Slurm dry run each chain at the nearest of N = {}",
                rates
                    .iter()
                    .map(|r| r.n.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        } else {
            String::new()
        }
    );
    Ok(())
}

/// The busy process of `--under-load`: spins on one core until `secs` have
/// passed (so it ends even if its parent dies without ending it).
fn burn(secs: f64) {
    let end = Instant::now() + Duration::from_secs_f64(secs.clamp(0.0, 3600.0));
    let mut x = 1u64;
    while Instant::now() < end {
        for _ in 0..10_000 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    }
}

/// Busy processes started by `--under-load`, each ended by its PID (kill,
/// then reaped) when this is dropped, however the measurement ends.
struct Load(Vec<Child>);

impl Load {
    fn start(k: usize, secs: f64) -> anyhow::Result<Load> {
        let exe = std::env::current_exe()?;
        let mut load = Load(Vec::new());
        for _ in 0..k {
            load.0.push(
                Command::new(&exe)
                    .args(["bench", "--burn", &format!("{secs}")])
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()?,
            );
        }
        Ok(load)
    }

    fn pids(&self) -> Vec<u32> {
        self.0.iter().map(Child::id).collect()
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// `--under-load`: per N, a 1-thread and an all-threads run warmed up
/// before the load starts, timed `repeats` times without it and `repeats`
/// times with it, the two thread counts alternating (which goes first flips
/// every round), so that both see the same machine.
fn under_load(args: &Args) -> anyhow::Result<()> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let all = rayon::current_num_threads().max(2);
    let k = args.load.unwrap_or(cores);
    let reps = args.repeats.max(1);
    outln!(
        "phi = {}, gdot = {}, warm-up {} steps, {} x {} steps per thread count, without and then with {k} busy processes; {cores} cores",
        args.phi,
        args.gdot,
        args.warmup,
        reps,
        args.steps
    );
    outln!(
        "{:>8} {:>7} {:>25} {:>22} {:>24}",
        "N",
        "threads",
        "idle Mps/s med (range)",
        "load Mps/s med (range)",
        "load speed-up med (range)"
    );
    for &n in &args.sizes {
        let mut runs = Vec::new();
        for threads in [1, all] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()?;
            let mut sim = bench_sim(args, n, args.warmup + 2 * reps * args.steps)?;
            pool.install(|| sim.advance(args.warmup));
            runs.push((threads, pool, sim));
        }
        let ps = n as f64 * args.steps as f64;
        let time_rounds = |runs: &mut Vec<(usize, rayon::ThreadPool, Simulation)>| {
            let mut rates = vec![Vec::new(); runs.len()];
            for r in 0..reps {
                for q in 0..runs.len() {
                    let q = if r % 2 == 0 { q } else { runs.len() - 1 - q };
                    let (_, pool, sim) = &mut runs[q];
                    let t = Instant::now();
                    pool.install(|| sim.advance(args.steps));
                    rates[q].push(ps / t.elapsed().as_secs_f64() / 1e6);
                }
            }
            rates
        };
        let idle = time_rounds(&mut runs);
        // Long enough for the timed rounds at a tenth of the idle rate,
        // and at least a minute; ended by PID below in any case.
        let slowest = idle.iter().flatten().copied().fold(f64::INFINITY, f64::min);
        let bound = (60.0f64).max(20.0 * reps as f64 * ps / 1e6 / slowest.max(1e-9));
        let load = Load::start(k, bound)?;
        std::thread::sleep(Duration::from_millis(300));
        let loaded = time_rounds(&mut runs);
        let pids = load.pids();
        drop(load);
        for (q, (threads, ..)) in runs.iter().enumerate() {
            let speedup = if q == 0 {
                String::new()
            } else {
                // Per round: this thread count's rate over 1 thread's.
                spread_cell(&per_round_ratios(&loaded[q], &loaded[0]), 2, "x")
            };
            outln!(
                "{:>8} {:>7} {:>25} {:>22} {:>24}",
                n,
                threads,
                spread_cell(&idle[q], 2, ""),
                spread_cell(&loaded[q], 2, ""),
                speedup
            );
        }
        outln!("  load: PIDs {pids:?}, ended");
    }
    outln!(
        "wall-time rates; no load: the machine as it is (other users' processes included), load: with the busy processes added (one per core unless --load says otherwise, like a `cargo build` on every core). load speed-up: per round, all threads' rate over 1 thread's."
    );
    Ok(())
}

/// `--interleave`: one 1-thread run per N, all warmed up first; then
/// `repeats` rounds, each timing every N once (the order reversed every
/// other round), and per round each N's CPU cost per particle-step over
/// the smallest N's.
fn interleaved(args: &Args) -> anyhow::Result<()> {
    let reps = args.repeats.max(1) as usize;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let mut sizes = args.sizes.clone();
    sizes.sort_unstable();
    sizes.dedup();
    outln!(
        "phi = {}, gdot = {}, warm-up {} steps, 1 thread, {} interleaved rounds of >= {} steps (and >= {} CPU-s) per N",
        args.phi,
        args.gdot,
        args.warmup,
        reps,
        args.steps,
        args.min_cpu_seconds
    );
    let mut runs = Vec::new();
    for &n in &sizes {
        let mut sim = bench_sim(args, n, u64::MAX / 2)?;
        pool.install(|| sim.advance(args.warmup));
        // Steps per round: long enough for the CPU clock (these spans are
        // warm-up too).
        let mut steps = args.steps.max(1);
        loop {
            let c = cpu_seconds();
            pool.install(|| sim.advance(steps));
            match extended_steps(steps, cpu_seconds() - c, args.min_cpu_seconds) {
                Some(more) => steps = more,
                None => break,
            }
        }
        runs.push((n, steps, sim));
    }
    // ns per particle-step and list builds, per N and round.
    let mut cost = vec![Vec::with_capacity(reps); runs.len()];
    let mut builds = vec![0u64; runs.len()];
    for r in 0..reps {
        for q in 0..runs.len() {
            let q = if r % 2 == 0 { q } else { runs.len() - 1 - q };
            let (n, steps, sim) = &mut runs[q];
            let (c, b) = (cpu_seconds(), sim.list_builds());
            pool.install(|| sim.advance(*steps));
            cost[q].push(1e9 * (cpu_seconds() - c) / (*n as f64 * *steps as f64));
            builds[q] += sim.list_builds() - b;
        }
    }
    outln!(
        "{:>8} {:>9} {:>22} {:>26} {:>16}",
        "N",
        "steps",
        "CPU-ns med (range)",
        "vs smallest N med (range)",
        "builds/1000 st"
    );
    for (q, (n, steps, _)) in runs.iter().enumerate() {
        let ratio = if q == 0 {
            String::new()
        } else {
            spread_cell(&per_round_ratios(&cost[q], &cost[0]), 3, "x")
        };
        outln!(
            "{:>8} {:>9} {:>22} {:>26} {:>16.2}",
            n,
            steps,
            spread_cell(&cost[q], 1, ""),
            ratio,
            1000.0 * builds[q] as f64 / (*steps as f64 * reps as f64)
        );
    }
    outln!(
        "CPU time per particle-step; vs smallest N: per round, this N's cost over the smallest N's in the same round (rounds alternate the order), median and range."
    );
    Ok(())
}

/// The run every mode of the bench times: N disks at the bench's φ and
/// γ̇ from the random start of seed 1, at most `steps` steps long.
fn bench_sim(args: &Args, n: usize, steps: u64) -> anyhow::Result<Simulation> {
    let spec = RunSpec::new(
        Model::default(),
        StatePoint {
            n,
            phi: args.phi,
            gdot: args.gdot,
        },
        Init::Random { seed: 1 },
        Length::Steps(steps),
    );
    Ok(Simulation::new(spec).map_err(jamming::error::BadInput::wrap)?)
}

/// Per round, `a`'s value over `b`'s.
fn per_round_ratios(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x / y).collect()
}

/// Median, smallest and largest of `v` (NaN for an empty `v`).
fn spread(v: &[f64]) -> (f64, f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let mut w = v.to_vec();
    let m = median(&mut w);
    (m, w[0], w[w.len() - 1])
}

/// A table cell of [`spread`]: "median<unit> (smallest-largest)", each to
/// `digits` decimals.
fn spread_cell(v: &[f64], digits: usize, unit: &str) -> String {
    let (m, lo, hi) = spread(v);
    format!("{m:.digits$}{unit} ({lo:.digits$}-{hi:.digits$})")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One line per thread count, each N's cost over the smallest N's of
    /// that thread count (not of another): 2 ns at 4096 and 3 at 262144 is
    /// 1.50x, and the 2-thread line compares with its own 4096.
    #[test]
    fn costs_are_per_thread_count_against_the_smallest_n() {
        let lines = cost_lines(&[
            (1, 4096, 2.0, 2.5),
            (2, 4096, 2.2, 1.2),
            (1, 262_144, 3.0, 3.5),
            (2, 262_144, 4.4, 2.4),
        ]);
        assert_eq!(lines.len(), 2);
        assert_eq!(
            lines[0],
            "cost per particle-step, 1 thread: N = 4096: 2.0 CPU-ns (2.5 wall); N = 262144: 3.0 CPU-ns (3.5 wall, 1.50x N = 4096)"
        );
        assert!(lines[1].starts_with("cost per particle-step, 2 threads:"));
        assert!(
            lines[1].ends_with("(2.4 wall, 2.00x N = 4096)"),
            "{}",
            lines[1]
        );
    }

    /// The ratios pair each round with its own round: a host twice as slow
    /// in round 2 for both N leaves every round's ratio at 1.5 (range
    /// 1.5-1.5), and the same costs paired with other rounds do not.
    #[test]
    fn interleaved_ratios_are_per_round() {
        let small = [2.0, 4.0, 2.0];
        let large = [3.0, 6.0, 3.0];
        let r = per_round_ratios(&large, &small);
        // Exact: 3/2 and 6/4 are both exactly 1.5 in binary.
        assert_eq!(r, vec![1.5, 1.5, 1.5]);
        assert_eq!(spread(&r), (1.5, 1.5, 1.5));
        // Rounds paired wrongly (the slow round against a fast one) are
        // not 1.5: the pairing matters.
        let shifted = per_round_ratios(&large, &[4.0, 2.0, 2.0]);
        assert_ne!(spread(&shifted), (1.5, 1.5, 1.5));
        assert_eq!(spread(&[3.0, 1.0, 2.0, 10.0]), (2.5, 1.0, 10.0));
        assert!(spread(&[]).0.is_nan());
        // The cells the two tables print: median, unit, then the range.
        assert_eq!(
            spread_cell(&[1.0, 1.25, 1.5], 3, "x"),
            "1.250x (1.000-1.500)"
        );
        assert_eq!(spread_cell(&[16.8, 30.7, 16.3], 1, ""), "16.8 (16.3-30.7)");
    }

    #[test]
    fn a_long_enough_span_is_not_extended() {
        assert_eq!(extended_steps(1000, 0.3, 0.25), None);
        assert_eq!(extended_steps(1000, 0.25, 0.25), None);
    }

    #[test]
    fn a_short_span_is_extended_past_the_minimum() {
        // 0.01 s for 1000 steps: 0.25 s needs 25 000, asked with 50 % to spare.
        let k = extended_steps(1000, 0.01, 0.25).expect("extended");
        assert!(k as f64 * 0.01 / 1000.0 >= 0.25, "{k}");
        assert!(k <= 40_000, "not wildly more than needed: {k}");
        // A span the clock read as 0 s grows by a fixed factor, not to ∞.
        assert_eq!(extended_steps(10, 0.0, 0.25), Some(640));
        // A nearly long enough span still at least doubles (progress).
        assert_eq!(extended_steps(100, 0.249, 0.25), Some(200));
    }

    #[test]
    fn extension_stops_at_the_cap() {
        assert_eq!(
            extended_steps(MAX_TIMED_STEPS / 2, 1e-9, 0.25),
            Some(MAX_TIMED_STEPS)
        );
        assert_eq!(extended_steps(MAX_TIMED_STEPS, 0.0, 0.25), None);
    }
}
