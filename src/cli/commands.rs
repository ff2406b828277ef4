//! The subcommands that analyse procedures: keyframe, analyze, report, series, bench, batch and merge.

use std::path::Path;

use anyhow::Context;
use serde_json::json;

use stenoscope::workflow::analyze::DepthChoice;
use stenoscope::workflow::{ProcedureAnalysis, Request};

use super::args::{
    AnalyzeArgs, BatchArgs, BenchArgs, CalibrateLightArgs, KeyframeArgs, MergeArgs, ReportArgs,
    SeriesArgs,
};
use super::output::{progress_bar, run, write_json};

/// The keyframe JSON: the analysis' fields, then `per_frame` serialized from the
/// records themselves. A 20-minute recording has 30 000 of them; as a `Value`
/// tree, printed to a string and copied once more for the file, they cost tens
/// of megabytes at the end of the run (below the decoding peak on the
/// recordings of `tools/memory-bench.sh`, but growing with the length).
#[derive(serde::Serialize)]
struct KeyframeJson<'a> {
    #[serde(flatten)]
    head: &'a serde_json::Value,
    #[serde(skip_serializing_if = "Option::is_none")]
    per_frame: Option<&'a [stenoscope::workflow::keyframe::FrameRecord]>,
}

pub(crate) fn series(args: &SeriesArgs) -> anyhow::Result<()> {
    use stenoscope::io::dicom::series;
    let found = series::list(&args.path)?;
    if args.json {
        return write_json(&found, None);
    }
    if found.is_empty() {
        anyhow::bail!("{}: holds no DICOM files", args.path.display());
    }
    print!("{}", series::describe(&found));
    Ok(())
}

/// Measures as `analyze` says, writes the mesh if asked, and returns the analysis and its JSON.
fn analysis(args: &AnalyzeArgs) -> anyhow::Result<(ProcedureAnalysis, serde_json::Value)> {
    let a = run(&args.request()?)?;
    let mut json = serde_json::to_value(&a)?;
    if let (Some(mesh), Some(fa)) = (&args.mesh, a.measured.as_ref().and_then(|m| m.frame.as_ref()))
    {
        stenoscope::io::ply::write(mesh, &fa.cloud, &fa.frame)?;
        json["mesh"] = json!(mesh);
    }
    Ok((a, json))
}

pub(crate) fn analyze(args: &AnalyzeArgs) -> anyhow::Result<()> {
    let (_, json) = analysis(args)?;
    write_json(&json, args.json.as_deref())
}

/// `calibrate-light`: the spot's μ found from the procedure, written into a
/// copy of the calibration (at its own size; only `light.spot_mu` changes).
pub(crate) fn calibrate_light(args: &CalibrateLightArgs) -> anyhow::Result<()> {
    let a = run(&args.request()?)?;
    let Some((path, _)) = &a.calibration else {
        anyhow::bail!("{}: no calibration: pass --calib FILE", args.input.display());
    };
    let measured = a.measured.as_ref().context("not measured")?;
    if measured.keyframe.is_none() {
        anyhow::bail!(
            "{}: no keyframe: the track never ended; pass --keyframe N (the fit uses the frames up to it)",
            args.input.display()
        );
    }
    let Some(found) = &measured.light else {
        anyhow::bail!(
            "{}: no light found: no window of {} frames up to the keyframe shows enough of the wall \
             (rings of 35-60 degrees around the lumen); {} is unchanged",
            args.input.display(),
            stenoscope::pipeline::selfcal::RingParams::default().window,
            path.display()
        );
    };
    if found.outside_bounds() {
        eprintln!(
            "warning: the spot's μ fitted, {:.2}, lies outside the plausible range {:.2}-{:.2}: the light \
             model does not explain this procedure's light (inter-reflection, a strong lens fall-off), \
             and the μ written reproduces that light over the rays fitted",
            found.fitted_spot_mu, found.bounds[0], found.bounds[1]
        );
    }
    let mut cal = stenoscope::io::calib::load(path)?;
    cal.light = found.light(cal.light);
    let text = serde_json::to_string_pretty(&stenoscope::io::calib::to_json(&cal))?;
    std::fs::write(&args.out, text + "\n")
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    // `outside_bounds` beside the fit, where `analyze` writes it.
    let mut light_calibration = serde_json::to_value(found)?;
    light_calibration["outside_bounds"] = json!(found.outside_bounds());
    let json = json!({
        "input": args.input,
        "calibration": path,
        "out": args.out,
        "light_calibration": light_calibration,
        "light": cal.light,
    });
    write_json(&json, None)
}

pub(crate) fn report(args: &ReportArgs) -> anyhow::Result<()> {
    if args.patient_id.is_some() && args.dicom.is_none() && args.dicom_sr.is_none() {
        anyhow::bail!("--patient-id names the patient of DICOM output: give --dicom or --dicom-sr");
    }
    let (a, mut json) = analysis(&args.analysis)?;
    let meta = stenoscope::report::ReportMeta {
        label: &args.label,
        operator: &args.operator,
        include_patient: args.analysis.pass.include_patient,
    };
    let (bytes, date) = stenoscope::report::build(&a, &meta)?;
    // The DICOM objects first: they are checked (patient, measurement) before any file is written.
    let outputs = stenoscope::report::dicom::Outputs {
        pdf: args.dicom.as_deref(),
        sr: args.dicom_sr.as_deref(),
        patient_id: args.patient_id.as_deref(),
    };
    if outputs.pdf.is_some() || outputs.sr.is_some() {
        let filed = stenoscope::report::dicom::file(&a, &bytes, &outputs)?;
        for p in [outputs.pdf, outputs.sr].into_iter().flatten() {
            eprintln!("DICOM written to {} (study {})", p.display(), filed.study_instance_uid);
        }
    }
    std::fs::write(&args.out, bytes)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    json["report"] =
        json!({"pdf": args.out, "label": args.label, "operator": args.operator, "date": date});
    if let Some(p) = &args.dicom {
        json["report"]["dicom"] = json!(p);
    }
    if let Some(p) = &args.dicom_sr {
        json["report"]["dicom_sr"] = json!(p);
    }
    write_json(&json, args.analysis.json.as_deref())?;
    if let Some(csv_path) = &args.csv {
        let mut w = csv::Writer::from_path(csv_path)
            .with_context(|| format!("cannot write {}", csv_path.display()))?;
        let num = |k: &str| json[k].as_f64().map_or(String::new(), |v| format!("{v:.4}"));
        let pair = |k: &str, i: usize| match &json[k][i] {
            serde_json::Value::Number(n) if n.is_u64() => n.to_string(),
            v => v.as_f64().map_or(String::new(), |v| format!("{v:.4}")),
        };
        let band = |k: &str, i: usize| {
            json["band"][k][i].as_f64().map_or(String::new(), |v| format!("{v:.4}"))
        };
        w.write_record([
            "label",
            "operator",
            "date",
            "input",
            "keyframe",
            "keyframe_source",
            "measured_frame",
            "psa",
            "psd",
            "psa_band_min",
            "psa_band_median",
            "psa_band_max",
            "psa_interval_low",
            "psa_interval_high",
            "psd_interval_low",
            "psd_interval_high",
            "grade_range_low",
            "grade_range_high",
            "light_range",
            "myer_cotton",
            "depth_model",
            "measurable",
        ])?;
        w.write_record([
            args.label.clone(),
            args.operator.clone(),
            date,
            args.analysis.input.display().to_string(),
            json["keyframe"].as_u64().map_or(String::new(), |k| k.to_string()),
            json["keyframe_source"].as_str().unwrap_or_default().to_string(),
            json["measured_frame"].as_u64().map_or(String::new(), |k| k.to_string()),
            num("psa"),
            num("psd"),
            band("psa", 0),
            band("psa", 1),
            band("psa", 2),
            pair("psa_interval", 0),
            pair("psa_interval", 1),
            pair("psd_interval", 0),
            pair("psd_interval", 1),
            pair("grade_range", 0),
            pair("grade_range", 1),
            json["uncertainty"]["ranges"]["source"].as_str().unwrap_or_default().to_string(),
            json["myer_cotton"].as_str().unwrap_or_default().to_string(),
            json["depth_model"].as_str().unwrap_or_default().to_string(),
            json["measurable"].to_string(),
        ])?;
        w.flush().with_context(|| format!("cannot write {}", csv_path.display()))?;
    }
    eprintln!("report written to {}", args.out.display());
    Ok(())
}

pub(crate) fn bench(args: &BenchArgs) -> anyhow::Result<()> {
    use stenoscope::eval::bench::{self as b, Method};
    let mut methods = Vec::new();
    for m in args.methods.split(',').map(str::trim).filter(|m| !m.is_empty()) {
        match m {
            "intensity" => methods.push(Method::Intensity),
            "slic" => methods.push(Method::Slic),
            "manual" => methods.push(Method::Manual),
            "sam" => {
                if args.sam_encoder.is_none() || args.sam_decoder.is_none() {
                    eprintln!(
                        "sam: skipped: it needs --sam-encoder and --sam-decoder (ONNX exports of SAM or MobileSAM)"
                    );
                } else {
                    methods.push(Method::Sam);
                }
            }
            other => anyhow::bail!(
                "unknown method '{other}' in --methods: expected intensity, slic, sam or manual"
            ),
        }
    }
    let mut sam = match (&args.sam_encoder, &args.sam_decoder) {
        (Some(e), Some(d)) if methods.contains(&Method::Sam) => Some(b::SamRunner {
            sam: stenoscope::io::sam::Sam::load(e, d, stenoscope::io::sam::SamNames::default())?,
            stride: args.sam_stride,
        }),
        _ => None,
    };
    let depth = DepthChoice::parse(&args.depth).map_err(anyhow::Error::msg)?;
    let seqs = stenoscope::eval::dataset::load(&args.dataset)?;
    let bar = progress_bar((seqs.len() * methods.len()) as u64, "bench");
    let mut results = Vec::new();
    for (i, seq) in seqs.iter().enumerate() {
        for (j, &m) in methods.iter().enumerate() {
            bar.set_message(format!("{} {}", seq.name, m.name()));
            results.push(b::run_one(seq, m, &depth, sam.as_mut()));
            bar.set_position((i * methods.len() + j + 1) as u64);
        }
    }
    bar.finish_and_clear();
    let t2: Vec<b::Table2Row> = methods.iter().map(|&m| b::table2(m, &results)).collect();
    let t3: Vec<b::Table3Row> = methods.iter().flat_map(|&m| b::table3(m, &results)).collect();
    let md = stenoscope::eval::tables::write(&args.out, &t2, &t3, &results, seqs.len())?;
    println!("{md}");
    eprintln!("tables written to {}", args.out.display());
    Ok(())
}

pub(crate) fn keyframe(args: &KeyframeArgs) -> anyhow::Result<()> {
    let req = Request { to_end: args.per_frame, ..args.pass.request(&args.input)? };
    let a = run(&req)?;
    let mut head = serde_json::to_value(&a)?;
    head["elapsed_ms"] = json!(a.timings.keyframe);
    let per_frame = args.per_frame.then_some(a.per_frame.as_slice());
    write_json(&KeyframeJson { head: &head, per_frame }, args.json.as_deref())
}

pub(crate) fn batch(args: &BatchArgs) -> anyhow::Result<()> {
    use stenoscope::eval::batch::{self, Item, Shard};
    let items = match &args.manifest {
        Some(m) => batch::read_manifest(m)?,
        None if args.inputs.is_empty() => {
            anyhow::bail!("batch needs INPUT… or --manifest FILE.csv")
        }
        None => args.inputs.iter().map(|p| Item::new(p)).collect(),
    };
    let shard = match &args.shard {
        Some(s) => Shard::parse(s)?,
        None => {
            batch::shard_from_env(&|k| std::env::var(k).ok(), args.shards)?.unwrap_or(Shard::ALL)
        }
    };
    let mine = shard.take(&items);
    let base = Request {
        depth: DepthChoice::parse(&args.depth).map_err(anyhow::Error::msg)?,
        band: args.band,
        include_patient: args.include_patient,
        ..Request::new(Path::new(""))
    };
    // The light, the frame measured, the keyframe fallbacks and the reading
    // are part of the key: a procedure measured under another light (before
    // self-calibration was the default), at the keyframe with a band around
    // it (before the band's median frame), without the merge or lost keyframe or
    // before the stenosis was refined towards its rim is measured again.
    let options = format!(
        "depth={}|band={} before, every {}|light={}|frame=band median|keyframe fallbacks: unseen, merge, lost|stenosis: rim",
        args.depth,
        args.band,
        stenoscope::workflow::analyze::BAND_STEP,
        base.light.name()
    );
    let bar = progress_bar(mine.len() as u64, &format!("batch {}/{}", shard.index, shard.count));
    let summary =
        batch::run(&mine, &base, &options, &args.out, args.jobs, args.retry_failed, &|d, t| {
            bar.set_length(t as u64);
            bar.set_position(d as u64);
        })?;
    bar.finish_and_clear();
    eprintln!(
        "shard {}/{}: {} analysed, {} failed, {} already in {}",
        shard.index,
        shard.count,
        summary.done,
        summary.failed,
        summary.skipped,
        args.out.display()
    );
    Ok(())
}

pub(crate) fn merge(args: &MergeArgs) -> anyhow::Result<()> {
    use stenoscope::eval::{batch, bench as b};
    if args.inputs.is_empty() {
        anyhow::bail!("merge needs the batch outputs to combine");
    }
    let lines = batch::merge(&args.inputs)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let merged = args.out.join("merged.jsonl");
    let text: String = lines.iter().map(|v| format!("{v}\n")).collect();
    std::fs::write(&merged, text).with_context(|| format!("cannot write {}", merged.display()))?;
    let results = batch::scored(&lines);
    if !results.is_empty() {
        let t2 = vec![b::table2(b::Method::Intensity, &results)];
        let t3 = b::table3(b::Method::Intensity, &results);
        let md = stenoscope::eval::tables::write(&args.out, &t2, &t3, &results, results.len())?;
        println!("{md}");
    }
    eprintln!("{} procedures merged into {}", lines.len(), merged.display());
    Ok(())
}
