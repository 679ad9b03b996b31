//! I_ref for SPiDERMan's Eq. 4 held-out figure (issue 6, models/README.md): the one-crossing
//! knot-free cable of `sim::reference` rendered in the look of each state of a dataset, as
//! a trial renders I_ref in its own look.
//!
//! `cargo run --release --example spiderman_references -- SEED N OUT` writes
//! OUT/NNNNNN.png for states 0..N of `untangle dataset spiderman --seed SEED` (any --n,
//! --steps); `models/train/spiderman_eval.py --refs OUT` compares each with its state.
//!
//! `dataset::Episodes` draws one `Look` per state, in order, from
//! `dataset::look_stream(SEED)`; this replays that stream. The model test
//! (src/dataset/model_tests.rs) replays it from the `Episodes` itself.

use anyhow::{Context, Result, bail};
use std::path::PathBuf;
use untangle::dataset::look_stream;
use untangle::sim::reference::reference_world;
use untangle_hil::camera::Camera;
use untangle_hil::render::{Look, Renderer};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [seed, n, out] = args.as_slice() else {
        bail!(
            "usage: spiderman_references SEED N OUT (got {} arguments)",
            args.len()
        );
    };
    let seed: u64 = seed.parse().with_context(|| format!("SEED {seed:?}"))?;
    let n: usize = n.parse().with_context(|| format!("N {n:?}"))?;
    let out = PathBuf::from(out);
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let camera = Camera::overhead(640, 480);
    let world = reference_world(&camera)?;
    let mut renderer = Renderer::new(camera)?;
    let mut looks = look_stream(seed);
    for i in 0..n {
        let look = Look::sample(&mut looks);
        let path = out.join(format!("{i:06}.png"));
        renderer
            .render_world(&world, &look)?
            .save(&path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    println!("{n} reference images in {}", out.display());
    Ok(())
}
