//! The `synth` subcommand: phantom procedures and the mismatch suite.

use anyhow::Context;
use serde_json::json;

use super::args::{LensArg, SynthArgs};
use super::output::{progress_bar, write_json};

fn parse_size(s: &str) -> anyhow::Result<(usize, usize)> {
    let (w, h) =
        s.split_once(['x', 'X']).with_context(|| format!("--size must be WxH, got '{s}'"))?;
    Ok((
        w.trim().parse().with_context(|| format!("bad width in --size '{s}'"))?,
        h.trim().parse().with_context(|| format!("bad height in --size '{s}'"))?,
    ))
}

/// Writes the mismatch suite into `args.out`, one folder per case, analyses each
/// with its calibration as written and prints the tables (also `mismatch.md`).
fn mismatch_suite(args: &SynthArgs) -> anyhow::Result<()> {
    use stenoscope::eval::mismatch as em;
    use stenoscope::synth::mismatch::{self as sm, Kind, SeedSet};
    let seeds = match (args.seed_base, args.unseen) {
        (Some(base), _) => SeedSet::Drawn(base),
        (None, true) => SeedSet::Unseen,
        (None, false) => SeedSet::Working,
    };
    let mut cases = sm::suite(seeds);
    if let Some(unknown) = args.cases.iter().find(|n| !cases.iter().any(|c| &c.name == *n)) {
        let names: Vec<&str> = cases.iter().map(|c| c.name.as_str()).collect();
        anyhow::bail!("--cases: no case '{unknown}' in the suite (it has {})", names.join(", "));
    }
    if !args.cases.is_empty() {
        cases.retain(|c| args.cases.contains(&c.name));
    }
    if let Some(size) = &args.size {
        let (width, height) = parse_size(size)?;
        for c in &mut cases {
            (c.params.width, c.params.height) = (width, height);
        }
    }
    let bar = progress_bar(cases.len() as u64, "mismatch suite");
    let mut results = Vec::new();
    for c in &cases {
        bar.set_message(c.name.clone());
        let dir = args.out.join(&c.name);
        sm::write(&dir, &c.params, &c.perturbation, &|_, _| {})?;
        let truth = |k| sm::true_depth(&c.params, k).ok();
        results.push(em::score(&dir, &c.name, &truth)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let kinds: Vec<&str> = Kind::ALL.iter().map(Kind::name).collect();
    let md = em::markdown(&format!("Mismatch suite, {} seeds", seeds.name()), &results, &kinds);
    let md_path = args.out.join("mismatch.md");
    std::fs::write(&md_path, &md).with_context(|| format!("cannot write {}", md_path.display()))?;
    println!("{md}");
    Ok(())
}

pub(crate) fn synth(args: &SynthArgs) -> anyhow::Result<()> {
    use stenoscope::synth::{Lens, SynthParams, airway::Stenosis};
    if args.mismatch_suite {
        return mismatch_suite(args);
    }
    let (width, height) = parse_size(args.size.as_deref().unwrap_or("320x256"))?;
    let stenosis = if args.healthy {
        None
    } else {
        let v = args.stenosis.clone().unwrap_or_else(|| {
            let d = Stenosis::default();
            vec![d.ax, d.ay, d.ox, d.oy]
        });
        Some(Stenosis { ax: v[0], ay: v[1], ox: v[2], oy: v[3], length_mm: args.stenosis_length })
    };
    let params = SynthParams {
        frames: args.frames,
        width,
        height,
        lens: match args.lens {
            LensArg::Pinhole => Lens::Pinhole,
            LensArg::Fisheye => Lens::Fisheye,
        },
        fov_deg: args.fov_deg,
        fov_border: args.fov_border,
        stenosis,
        noise: args.noise,
        seed: args.seed,
        patient: args.patient.clone(),
        approach_frames: if args.oropharynx { args.approach_frames } else { 0 },
        ..SynthParams::default()
    };
    if args.dataset {
        let plan = stenoscope::synth::output::dataset_plan(&params);
        let plan: Vec<_> = plan.into_iter().take(args.dataset_sequences).collect();
        let bar = progress_bar((plan.len() * args.frames) as u64, "rendering dataset");
        let mut rows = Vec::new();
        for (k, (name, p)) in plan.iter().enumerate() {
            let w = stenoscope::synth::output::write(
                &args.out.join(name),
                p,
                args.max_qp,
                &|done, _| bar.set_position((k * args.frames + done) as u64),
            )?;
            rows.push(json!({"sequence": name, "patient": p.patient, "psa": w.psa, "keyframe_interval": w.interval.map(|(a, b)| [a, b])}));
        }
        bar.finish_and_clear();
        return write_json(&json!({"out": args.out, "sequences": rows}), None);
    }
    let bar = progress_bar(args.frames as u64, "rendering");
    let written = stenoscope::synth::output::write(&args.out, &params, args.max_qp, &|done, _| {
        bar.set_position(done as u64)
    })?;
    bar.finish_and_clear();
    let out = json!({
        "out": written.dir,
        "frames": written.frames,
        "keyframe_interval": written.interval.map(|(a, b)| [a, b]),
        "psa": written.psa,
    });
    write_json(&out, None)
}
