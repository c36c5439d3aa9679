//! `engram report`: the paper's figures and tables from the log alone.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use engram_events::Event;
use engram_report::analysis::{self, LogFacts, RunRecord, STEPS};
use engram_report::plot::{self, Figure, Panel, Series};
use engram_report::tables;

/// Arguments of `engram report`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory.
    #[arg(long, value_name = "DIR", default_value = "report")]
    out: PathBuf,
}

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
    let warm: Vec<&RunRecord> = facts.runs.iter().filter(|r| r.transferred > 0).collect();
    let mut figs = vec![(
        "curves_all".to_string(),
        curves(
            "Mean of max(Q3) of % success, all parts, cold start",
            &[("all parts".into(), cold.clone())],
        ),
    )];
    if !warm.is_empty() {
        figs.push((
            "cold_vs_transfer".into(),
            curves(
                "Cold start vs transfer: mean of max(Q3) of % success",
                &[("cold".into(), cold), ("transfer".into(), warm)],
            ),
        ));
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
         sign-flip p-value (exact up to {} pairs).\n\n\
         | arm | part | metric | pairs | mean diff | 95 % CI | p |\n|---|---|---|---|---|---|---|\n",
        engram_report::paired::BOOTSTRAP_SAMPLES,
        engram_report::paired::EXACT_PAIRS_MAX
    );
    for c in &comparisons {
        md.push_str(&format!(
            "| {} | {} | {} | {} | {:+.2} | [{:+.2}, {:+.2}] | {:.4} |\n",
            c.arm,
            c.part.as_deref().unwrap_or("**pooled**"),
            c.metric.name(),
            c.pairs,
            c.mean_diff,
            c.ci95.0,
            c.ci95.1,
            c.p_value
        ));
    }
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

/// The report as markdown (tables; figures linked by file name).
pub fn markdown(facts: &LogFacts, figure_names: &[String]) -> String {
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
    md.push_str("\n## Figures\n\n");
    for f in figure_names {
        md.push_str(&format!("![{f}]({f}.png) ([svg]({f}.svg))\n\n"));
    }
    md
}

/// `engram report`: reads the whole log in `data`, writes the figures and `report.md`
/// into `--out`.
pub fn run(data: &Path, args: Args) -> anyhow::Result<ExitCode> {
    let store = super::open(data)?;
    let out = args.out.as_path();
    let events: Vec<Event> = store
        .read_from(0)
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
    let md = markdown(&facts, &names);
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
    use super::{file_stem, paired_section};
    use engram_report::analysis::{RunRecord, TrialPoint};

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
            md.contains("| transfer-3 | **pooled** | final mean (%) | 1 | +10.00"),
            "{md}"
        );
        assert!(md.contains("run 2 (peg, transfer-3)"), "{md}");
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
