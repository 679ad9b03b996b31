//! `untangle dataset hulk|loki|spiderman --n N --seed S --out DIR`: training data from the
//! HIL world (issue 6; format in models/README.md). Prints the throughput (scenes/s), the
//! figure that sizes N on this machine.

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;
use untangle::dataset::from_logs::{LogEpisodes, logs_in};
use untangle::dataset::{DatasetKind, EpisodeConfig, Summary, write_dataset, write_states};

#[derive(Args, Debug)]
pub struct DatasetArgs {
    /// Which model's data: hulk (scenes), loki (crops) or spiderman (scenes + pairs).
    kind: DatasetKind,
    /// Items to write: scenes for hulk/spiderman, crops for loki.
    #[arg(long)]
    n: usize,
    /// Dataset seed: world seeds are seed·10⁶ + episode, looks and crops drawn from it.
    #[arg(long)]
    seed: u64,
    /// Output directory (created).
    #[arg(long)]
    out: PathBuf,
    /// Oracle Node Deletions recorded after each initial knot (partly loosened states).
    #[arg(long, default_value_t = 3)]
    steps: usize,
    /// Start each episode as the closed loop does: record the generated knot, then pull
    /// its endpoints to w_l and w_r (the planner's defaults) with a Reidemeister move and
    /// record the state after it, before the Node Deletions.
    #[arg(long)]
    reidemeister: bool,
    /// Instead of oracle episodes, label the pictures of these `untangle sim` log
    /// directories (one episode per trial log; `--n` caps the items, `--seed` seeds LOKI's
    /// crop offsets): the states the closed loop reached.
    #[arg(long, value_name = "DIR", num_args = 1.., conflicts_with_all = ["steps", "reidemeister"])]
    from_logs: Vec<PathBuf>,
}

pub fn run(a: DatasetArgs) -> Result<ExitCode> {
    let start = Instant::now();
    let cfg = EpisodeConfig {
        seed: a.seed,
        steps: a.steps,
        reidemeister: a.reidemeister.then(|| {
            let p = untangle::planner::PlannerConfig::default();
            [p.w_l, p.w_r]
        }),
    };
    let n = a.n;
    let progress = |done| eprint!("\r{done}/{n}");
    let summary = if a.from_logs.is_empty() {
        write_dataset(a.kind, n, cfg, &a.out, progress)
    } else {
        let logs = logs_in(&a.from_logs)?;
        if logs.is_empty() {
            anyhow::bail!("--from-logs: no .mcap trial logs in {:?}", a.from_logs);
        }
        let summary = Summary {
            seed: a.seed,
            ..Summary::default()
        };
        write_states(
            a.kind,
            n,
            &mut LogEpisodes::new(logs),
            summary,
            &a.out,
            progress,
        )
    }
    .with_context(|| format!("writing the {:?} dataset to {}", a.kind, a.out.display()))?;
    eprintln!();
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{}: {} items from {} states of {} episodes in {secs:.1} s ({:.2} states/s); \
         skipped scenes per tier 1-4: {:?}; failed node deletions: {}; failed Reidemeister moves: {}; pairs: {}; knots: {}",
        summary.kind,
        summary.items,
        summary.states,
        summary.episodes,
        summary.states as f64 / secs,
        summary.skipped_per_tier,
        summary.failed_node_deletions,
        summary.failed_reidemeisters,
        summary.pairs,
        summary.knots.join(", ")
    );
    Ok(ExitCode::SUCCESS)
}
