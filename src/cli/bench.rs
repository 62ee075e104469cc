//! `jamming bench`: engine throughput (particle-steps per second, wall and
//! CPU) and peak resident memory at several N, with one thread and with all
//! threads, at φ = 0.8434, γ̇ = 1e-4 after a warm-up from a random start.
//! Compare programs by CPU seconds of runs of two lengths so start-up
//! cancels; this machine may be shared, so each timing is the best of a few
//! repeats.

use std::time::Instant;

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
    /// Timed steps per repeat.
    #[arg(long, default_value_t = 1000)]
    pub steps: u64,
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

pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    let all = rayon::current_num_threads()
        .max(1)
        .min(all.max(rayon::current_num_threads()));
    let mut thread_counts = vec![1];
    if all > 1 {
        thread_counts.push(all);
    }
    println!(
        "phi = {}, gdot = {}, warm-up {} steps, best of {} x {} steps",
        args.phi, args.gdot, args.warmup, args.repeats, args.steps
    );
    println!(
        "{:>8} {:>7} {:>14} {:>14} {:>9} {:>12} {:>10}",
        "N", "threads", "Mps/s (wall)", "Mps/s (CPU)", "builds", "peak RSS MB", "B/particle"
    );
    // (N, particle-steps, CPU seconds) of the 1-thread run at the largest N.
    let mut record: Option<(usize, f64, f64)> = None;
    for &n in &args.sizes {
        let mut base = 0.0;
        for &threads in &thread_counts {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()?;
            let rss0 = status_kb("VmRSS:").unwrap_or(0);
            reset_peak();
            let (wall, cpu, builds, peak) =
                pool.install(|| -> anyhow::Result<(f64, f64, u64, u64)> {
                    let spec = RunSpec::new(
                        Model::default(),
                        StatePoint {
                            n,
                            phi: args.phi,
                            gdot: args.gdot,
                        },
                        Init::Random { seed: 1 },
                        Length::Steps(args.warmup + args.repeats * args.steps),
                    );
                    let mut sim = Simulation::new(spec).map_err(jamming::error::BadInput::wrap)?;
                    sim.advance(args.warmup);
                    let b0 = sim.list_builds();
                    let (mut wall, mut cpu) = (f64::INFINITY, f64::INFINITY);
                    for _ in 0..args.repeats {
                        let (t, c) = (Instant::now(), cpu_seconds());
                        sim.advance(args.steps);
                        wall = wall.min(t.elapsed().as_secs_f64());
                        cpu = cpu.min(cpu_seconds() - c);
                    }
                    let peak = status_kb("VmHWM:").unwrap_or(0);
                    Ok((wall, cpu, sim.list_builds() - b0, peak))
                })?;
            let ps = n as f64 * args.steps as f64;
            let rate = ps / wall / 1e6;
            if threads == 1 {
                base = rate;
                if record.is_none_or(|(m, _, _)| n >= m) {
                    record = Some((n, ps, cpu));
                }
            }
            let extra = (peak.saturating_sub(rss0)) as f64 * 1024.0 / n as f64;
            let speedup = if threads > 1 && base > 0.0 {
                format!("  ({:.2}x)", rate / base)
            } else {
                String::new()
            };
            println!(
                "{:>8} {:>7} {:>14.2} {:>14.2} {:>9} {:>12.1} {:>10.0}{speedup}",
                n,
                threads,
                rate,
                ps / cpu.max(1e-9) / 1e6,
                builds,
                peak as f64 / 1024.0,
                extra,
            );
        }
    }
    println!(
        "B/particle: peak RSS above the RSS before the run, per particle. CPU rate: per CPU-second of all threads."
    );
    if let Some((n, ps, cpu)) = record
        && !args.no_record
    {
        // CPU time may be accounted at scheduler ticks (a few ms): a shorter
        // span can read as ~0 CPU seconds and an absurd rate, which would
        // price a campaign at nothing.
        if cpu < MIN_RECORDED_CPU_S {
            println!(
                "not recorded: the timed span at N = {n} used {cpu:.4} CPU-s (< {MIN_RECORDED_CPU_S} s); use more --steps"
            );
            return Ok(());
        }
        let rate = ps / cpu;
        let store = jamming::store::Store::open(&global.store);
        store.write_bench(&jamming::store::BenchRecord {
            particle_steps_per_core_second: rate,
            n: n as u64,
            phi: args.phi,
            gdot: args.gdot,
            program_version: String::new(),
            created_at: 0,
        })?;
        println!(
            "recorded {rate:.3e} particle-steps/CPU-s (1 thread, N = {n}) in {}: `run --dry-run` prices with it",
            store.bench_path().display()
        );
    }
    Ok(())
}
