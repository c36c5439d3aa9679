//! `engram report`: the paper's figures and tables from the log alone.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use engram_events::Event;
use engram_report::analysis::{self, LogFacts, RunRecord, STEPS};
use engram_report::paired::Comparison;
use engram_report::plot::{self, Figure, Panel, Series};
use engram_report::tables;

/// Arguments of `engram report`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory (default: DATA/report, beside the log it reports on).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// An arm against another on the same seeds, `ARM:AGAINST` (repeatable; default: the
    /// paired experiment's transfers against their controls, [`CONTRASTS`]).
    #[arg(long = "contrast", value_name = "ARM:AGAINST", value_parser = parse_contrast)]
    contrasts: Vec<(String, String)>,
}

/// `ARM:AGAINST` → (arm, against); both names non-empty and different.
fn parse_contrast(s: &str) -> Result<(String, String), String> {
    match s.split_once(':') {
        Some((a, b)) if !a.is_empty() && !b.is_empty() && a != b => {
            Ok((a.to_string(), b.to_string()))
        }
        _ => Err(format!(
            "{s:?} is not ARM:AGAINST with two different arm names (e.g. transfer-3:farthest-3)"
        )),
    }
}

/// The arm-against-arm contrasts shown by default when the log has both arms: each
/// transfer against its negative control on the same seeds (similarity or luck?), what
/// the prior adds to the sets tried first, and the dose.
pub const CONTRASTS: [(&str, &str); 6] = [
    ("transfer-3", "farthest-3"),
    ("transfer-3", "random-3"),
    ("first-3", "prior-farthest-3"),
    ("prior-3", "prior-farthest-3"),
    ("prior-3", "first-3"),
    ("transfer-5", "transfer-1"),
];

const SPAN: f64 = 0.75;

fn series(label: &str, runs: &[&RunRecord], phases: &[engram_events::Phase]) -> Series {
    let curves: Vec<Vec<f64>> = runs
        .iter()
        .map(|r| analysis::max_q3_curve(&r.scores_in(phases)))
        .collect();
    let points = analysis::mean_curve(&curves);
    Series {
        label: format!("{label} ({} runs)", runs.len()),
        smooth: analysis::loess(&points, SPAN),
        points,
    }
}

fn curves(title: &str, groups: &[(String, Vec<&RunRecord>)]) -> Figure {
    Figure::Curves {
        title: title.into(),
        panels: STEPS
            .iter()
            .map(|(name, phases)| Panel {
                title: (*name).into(),
                series: groups.iter().map(|(l, rs)| series(l, rs, phases)).collect(),
            })
            .collect(),
    }
}

/// An object name made safe as part of a file name: letters, digits, `-`, `_` and `.`
/// stay, everything else (a `/`, a control character) becomes `_`, and a leading `.`
/// too, so no name can leave the output folder or hide there (`..`, `cell-1/peg`). A
/// name that had to change, is long, or could be taken for a figure of the whole log
/// (`all`) gets its digest appended, so two objects never share a file; stems stay
/// far below the file system's 255 bytes.
pub fn file_stem(name: &str) -> String {
    const STEM_CHARS_MAX: usize = 64;
    let mut stem: String = name
        .chars()
        .take(STEM_CHARS_MAX)
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if stem.starts_with('.') {
        stem.replace_range(..1, "_");
    }
    if stem != name || name == "all" {
        let digest = name.bytes().fold(0x811c_9dc5u32, |h, b| {
            (h ^ u32::from(b)).wrapping_mul(0x0100_0193)
        });
        stem.push_str(&format!("-{digest:08x}"));
    }
    stem
}

fn write(out: &Path, name: &str, fig: &Figure) -> anyhow::Result<()> {
    let svg = plot::svg(fig)?;
    std::fs::write(out.join(format!("{name}.svg")), svg)?;
    std::fs::write(out.join(format!("{name}.png")), plot::png(fig)?)?;
    Ok(())
}

/// The figures of a log, by file stem.
pub fn figures(facts: &LogFacts) -> Vec<(String, Figure)> {
    let cold: Vec<&RunRecord> = facts.runs.iter().filter(|r| r.transferred == 0).collect();
    let mut figs = vec![(
        "curves_all".to_string(),
        curves(
            "Mean of max(Q3) of % success, all parts, cold start",
            &[("all parts".into(), cold)],
        ),
    )];
    if let Some(fig) = matched_arms(&facts.runs) {
        figs.push(("arms_matched_parts".into(), fig));
    }
    let groups = analysis::groups(&facts.runs);
    let mut objects: Vec<&str> = Vec::new();
    for r in &facts.runs {
        if !objects.contains(&r.object.as_str()) {
            objects.push(&r.object);
        }
    }
    for o in objects {
        let mine: Vec<(String, Vec<&RunRecord>)> = groups
            .iter()
            .filter(|(_, rs)| rs.first().is_some_and(|r| r.object == o))
            .cloned()
            .collect();
        figs.push((
            format!("curves_{}", file_stem(o)),
            curves(&format!("{o}: mean of max(Q3) of % success"), &mine),
        ));
    }
    figs.push((
        "final_boxplot".into(),
        Figure::Boxes {
            title: "Final evaluations at the recommended parameters (mean per run)".into(),
            groups: groups
                .iter()
                .map(|(g, rs)| {
                    (
                        g.clone(),
                        rs.iter().filter_map(|r| r.final_mean()).collect(),
                    )
                })
                .collect(),
        },
    ));
    figs
}

/// Arms compared on matched parts only, pooled: the parts that have cold runs and runs
/// that carried points; an arm enters when it was run on every one of them (arms of
/// fewer parts, such as a dose on one pair, are in the per-part figures). Logs without
/// arm labels compare "cold" and "transfer" runs of those parts. `None` when no part has
/// both.
fn matched_arms(runs: &[RunRecord]) -> Option<Figure> {
    use std::collections::{BTreeMap, BTreeSet};
    let labelled = runs.iter().any(|r| !r.arm.is_empty());
    let arm_of = |r: &RunRecord| -> String {
        match (labelled, r.transferred) {
            (true, _) => r.arm.clone(),
            (false, 0) => BASELINE_ARM.into(),
            (false, _) => "transfer".into(),
        }
    };
    let mut parts_of: BTreeMap<String, BTreeSet<&str>> = BTreeMap::new();
    for r in runs {
        parts_of.entry(arm_of(r)).or_default().insert(&r.object);
    }
    let cold_parts = parts_of.get(BASELINE_ARM)?;
    let matched: BTreeSet<&str> = parts_of
        .iter()
        .filter(|(arm, _)| arm.as_str() != BASELINE_ARM)
        .flat_map(|(_, parts)| parts.intersection(cold_parts).copied())
        .collect();
    if matched.is_empty() {
        return None;
    }
    let mut arms: Vec<(String, Vec<&RunRecord>)> = Vec::new();
    for (arm, parts) in &parts_of {
        if !matched.is_subset(parts) {
            continue;
        }
        let rs: Vec<&RunRecord> = runs
            .iter()
            .filter(|r| arm_of(r) == *arm && matched.contains(r.object.as_str()))
            .collect();
        arms.push((arm.clone(), rs));
    }
    if arms.len() < 2 {
        return None;
    }
    // Cold first, so it keeps its colour across logs.
    arms.sort_by_key(|(arm, _)| arm != BASELINE_ARM);
    let names: Vec<&str> = matched.into_iter().collect();
    Some(curves(
        &format!(
            "Arms on the matched parts ({}): mean of max(Q3) of % success",
            names.join(", ")
        ),
        &arms,
    ))
}

/// The arm every other arm is compared with.
pub const BASELINE_ARM: &str = "cold";

/// Paired comparisons of every labelled arm against the `cold` arm (runs of a part with
/// the same seed), per part and pooled; empty when the log has no such arms.
fn paired_section(runs: &[RunRecord]) -> String {
    if !runs.iter().any(|r| r.arm == BASELINE_ARM) {
        return String::new();
    }
    let (comparisons, pairing) = engram_report::paired::compare(runs, BASELINE_ARM, 1);
    if comparisons.is_empty() {
        return String::new();
    }
    let mut md = format!(
        "\n## Paired comparisons: arm − {BASELINE_ARM} (same part, same seed)\n\n\
         Mean paired difference, bootstrap 95 % interval ({} resamples), two-sided paired \
         sign-flip p-value (exact up to {} pairs).\n\n",
        engram_report::paired::BOOTSTRAP_SAMPLES,
        engram_report::paired::EXACT_PAIRS_MAX
    );
    md.push_str(&comparison_table(&comparisons));
    if !pairing.unpaired.is_empty() {
        let list: Vec<String> = pairing
            .unpaired
            .iter()
            .map(|(run, part, arm)| format!("run {run} ({part}, {arm})"))
            .collect();
        md.push_str(&format!(
            "\nLeft out (no {BASELINE_ARM} run with the same seed): {}.\n",
            list.join(", ")
        ));
    }
    md
}

/// Comparisons as a markdown table: means of both arms, the paired difference with its
/// interval, the ratio with its interval, the p-value.
fn comparison_table(comparisons: &[Comparison]) -> String {
    let mut md = String::from(
        "| arm | against | part | metric | pairs | arm mean | against mean | mean diff | 95 % CI | arm / against [95 % CI] | p |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in comparisons {
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.2} | {:.2} | {:+.2} | [{:+.2}, {:+.2}] | {:.2} [{:.2}, {:.2}] | {} |\n",
            c.arm,
            c.against,
            c.part.as_deref().unwrap_or("**pooled**"),
            c.metric.name(),
            c.pairs,
            c.arm_mean,
            c.baseline_mean,
            c.mean_diff,
            c.ci95.0,
            c.ci95.1,
            c.arm_mean / c.baseline_mean,
            c.ratio_ci95.0,
            c.ratio_ci95.1,
            p_value(c.p_value)
        ));
    }
    md
}

/// A p-value to four places; below what four places show, `< 0.0001` rather than 0
/// (the sign-flip test's smallest is 1 / 20 001 past 16 pairs).
fn p_value(p: f64) -> String {
    if p < 1e-4 {
        "< 0.0001".into()
    } else {
        format!("{p:.4}")
    }
}

/// Arm-against-arm contrasts on the same seeds (`contrasts`, those whose arms the log
/// has); the trials metric counts to the `cold` run of the seed for both arms.
fn contrast_section(runs: &[RunRecord], contrasts: &[(String, String)]) -> String {
    let mut rng = engram_rng::Rng::new(2);
    let rows: Vec<Comparison> = contrasts
        .iter()
        .flat_map(|(a, b)| engram_report::paired::contrast(runs, a, b, BASELINE_ARM, &mut rng))
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    format!(
        "\n## Arm against arm (same part, same seed)\n\n\
         Each transfer against its control on the runs of a part whose seed both arms and \
         {BASELINE_ARM} have; trials count to that {BASELINE_ARM} run's final max(Q3) for \
         both. Statistics as above.\n\n{}",
        comparison_table(&rows)
    )
}

/// The report as markdown (tables; figures linked by file name).
pub fn markdown(
    facts: &LogFacts,
    contrasts: &[(String, String)],
    figure_names: &[String],
) -> String {
    let mut md = String::from("# Engram report\n\n");
    md.push_str(&format!(
        "{} finished runs, {} trials.\n\n",
        facts.runs.len(),
        facts.runs.iter().map(|r| r.trials.len()).sum::<usize>()
    ));
    if !facts.unfinished.is_empty() {
        md.push_str("Left out (unfinished): ");
        let list: Vec<String> = facts
            .unfinished
            .iter()
            .map(|(run, o, n)| format!("run {run} ({o}, {n} trials)"))
            .collect();
        md.push_str(&list.join(", "));
        md.push_str(".\n\n");
    }
    md.push_str("## Optimisation results (the paper's Table III)\n\n");
    md.push_str(&tables::table_iii(&analysis::table_iii(&facts.runs)));
    md.push_str("\n## Most similar known part\n\n");
    md.push_str(&tables::similarity(&analysis::similarity_rows(facts)));
    md.push_str("\n## Cost, and trials to 90 % of each run's own final max(Q3)\n\n");
    md.push_str(&tables::costs(&analysis::cost_rows(&facts.runs)));
    md.push_str(&paired_section(&facts.runs));
    md.push_str(&contrast_section(&facts.runs, contrasts));
    let carried = engram_report::transferred::rows(&facts.runs, 1);
    if !carried.is_empty() {
        md.push_str(
            "\n## What the carried sets scored on the new part\n\n\
             Per run: the mean score of its carried sets minus the mean of its own LHS points; \
             bootstrap 95 % interval over runs.\n\n",
        );
        md.push_str(&tables::transferred(&carried));
    }
    md.push_str("\n## Figures\n\n");
    for f in figure_names {
        md.push_str(&format!("![{f}]({f}.png) ([svg]({f}.svg))\n\n"));
    }
    md
}

/// `engram report`: reads the whole log in `data`, writes the figures and `report.md`
/// into `--out`. It reports this cell's own runs: records replicated from other cells
/// of a fleet (run ids are per cell) are left to those cells' reports.
pub fn run(data: &Path, args: Args) -> anyhow::Result<ExitCode> {
    let store = super::open(data)?;
    let out_dir = args.out.clone().unwrap_or_else(|| data.join("report"));
    let out = out_dir.as_path();
    let events: Vec<Event> = store
        .read_from(0)
        .filter(|r| r.as_ref().map_or(true, |r| r.origin.is_none()))
        .map(|r| r.map(|r| r.event))
        .collect::<Result<_, _>>()
        .context("reading the log")?;
    let facts = analysis::fold(&events);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let figs = figures(&facts);
    let mut names = Vec::new();
    for (name, fig) in &figs {
        write(out, name, fig).with_context(|| format!("writing figure {name}"))?;
        names.push(name.clone());
    }
    let contrasts: Vec<(String, String)> = if args.contrasts.is_empty() {
        CONTRASTS
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect()
    } else {
        args.contrasts.clone()
    };
    let md = markdown(&facts, &contrasts, &names);
    let file = out.join("report.md");
    std::fs::write(&file, &md).with_context(|| format!("writing {}", file.display()))?;
    print!("{md}");
    eprintln!(
        "wrote {} and {} figures (PNG + SVG) to {}",
        file.display(),
        names.len(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::{contrast_section, file_stem, matched_arms, paired_section};
    use engram_report::analysis::{RunRecord, TrialPoint};
    use engram_report::plot::Figure;

    fn labelled(run: u64, object: &str, arm: &str, transferred: usize) -> RunRecord {
        RunRecord {
            run,
            object: object.into(),
            infill: engram_events::InfillKind::Eqi,
            transferred_from: (transferred > 0).then(|| "src".into()),
            transferred,
            trials: Vec::new(),
            final_scores: Some(vec![1.0]),
            budget: 4,
            arm: arm.into(),
            seed: run,
        }
    }

    #[test]
    fn the_matched_figure_compares_arms_on_the_parts_they_share_with_cold() {
        let series_labels = |fig: Figure| match fig {
            Figure::Curves { title, panels } => (
                title,
                panels[0]
                    .series
                    .iter()
                    .map(|s| s.label.clone())
                    .collect::<Vec<_>>(),
            ),
            Figure::Boxes { .. } => panic!("not curves"),
        };
        // Cold on peg, peg-xl and plate; transfer-3 on peg and plate; a dose on peg only.
        let runs = [
            labelled(0, "peg", "cold", 0),
            labelled(1, "peg-xl", "cold", 0),
            labelled(2, "plate", "cold", 0),
            labelled(3, "peg", "transfer-3", 3),
            labelled(4, "plate", "transfer-3", 3),
            labelled(5, "peg", "transfer-1", 1),
        ];
        let (title, labels) = series_labels(matched_arms(&runs).expect("a figure"));
        assert!(title.contains("(peg, plate)"), "{title}");
        // peg-xl's cold run is left out; the one-part dose is not pooled.
        assert_eq!(labels, vec!["cold (2 runs)", "transfer-3 (2 runs)"]);
        // An unlabelled log: cold vs transfer on the parts that have both.
        let old = [
            labelled(0, "peg", "", 0),
            labelled(1, "peg-xl", "", 0),
            labelled(2, "peg", "", 3),
        ];
        let (title, labels) = series_labels(matched_arms(&old).expect("a figure"));
        assert!(title.contains("(peg)"), "{title}");
        assert_eq!(labels, vec!["cold (1 runs)", "transfer (1 runs)"]);
        assert!(matched_arms(&old[..2]).is_none(), "no transfer, no figure");
    }

    #[test]
    fn the_paired_section_compares_labelled_arms_and_names_the_unpaired() {
        let run = |run: u64, arm: &str, seed: u64, score: f64| RunRecord {
            run,
            object: "peg".into(),
            infill: engram_events::InfillKind::Eqi,
            transferred_from: None,
            transferred: 0,
            trials: (0..4)
                .map(|i| TrialPoint {
                    iteration: i,
                    phase: engram_events::Phase::Init,
                    score: Some(score),
                    wall_us: 1,
                })
                .collect(),
            final_scores: Some(vec![score]),
            budget: 4,
            arm: arm.into(),
            seed,
        };
        assert_eq!(
            paired_section(&[run(0, "", 1, 1.0)]),
            "",
            "no arms, no section"
        );
        let md = paired_section(&[
            run(0, "cold", 1, 10.0),
            run(1, "transfer-3", 1, 20.0),
            run(2, "transfer-3", 9, 20.0),
        ]);
        assert!(
            md.contains("| transfer-3 | cold | **pooled** | final mean (%) | 1 | 20.00 | 10.00 | +10.00 | [+10.00, +10.00] | 2.00 [2.00, 2.00] |"),
            "{md}"
        );
        assert!(md.contains("run 2 (peg, transfer-3)"), "{md}");
        let runs = [
            run(0, "cold", 1, 10.0),
            run(1, "transfer-3", 1, 30.0),
            run(2, "farthest-3", 1, 20.0),
        ];
        let pairs = |v: &[(&str, &str)]| -> Vec<(String, String)> {
            v.iter()
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect()
        };
        let md = contrast_section(
            &runs,
            &pairs(&[("transfer-3", "farthest-3"), ("prior-3", "first-3")]),
        );
        assert!(
            md.contains("| transfer-3 | farthest-3 | **pooled** | final mean (%) | 1 | 30.00 | 20.00 | +10.00 |"),
            "{md}"
        );
        assert!(
            !md.contains("prior-3"),
            "arms the log lacks are not shown: {md}"
        );
        assert_eq!(
            contrast_section(&runs, &pairs(&[("prior-3", "first-3")])),
            ""
        );
        assert_eq!(super::p_value(1.0 / 20_001.0), "< 0.0001");
        assert_eq!(super::p_value(0.0625), "0.0625");
        assert!(super::parse_contrast("transfer-3:farthest-3").is_ok());
        for bad in ["transfer-3", ":x", "a:a", "a:"] {
            assert!(super::parse_contrast(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn object_names_never_escape_the_report_folder() {
        assert_eq!(file_stem("peg"), "peg");
        assert!(file_stem("cell-1/peg").starts_with("cell-1_peg-"));
        assert!(file_stem("../../etc/passwd").starts_with("_._.._etc_passwd-"));
        assert!(file_stem("a\u{1b}[2Jb").starts_with("a__2Jb-"));
        for stem in ["/", "..", "a/../b", "\u{0}"].map(file_stem) {
            assert!(!stem.contains('/') && !stem.starts_with('.'), "{stem}");
        }
        // Names that would share a file do not.
        assert_ne!(file_stem("a/b"), file_stem("a_b"));
        assert_ne!(file_stem("all"), "all");
        assert!(file_stem(&"x".repeat(256)).len() < 100);
    }
}
