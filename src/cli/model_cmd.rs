//! `anatomik model check` and `anatomik model convert`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Subcommand;

use anatomik::math::DEG;
use anatomik::model::{Driver, Figure, Geometry, LinkId, MotionKind, Quantity};

use super::model_arg::{load_model, read_model_file};

#[derive(Subcommand, Debug)]
pub enum ModelCommand {
    /// Validate a model (built-in name or file) and print its tree.
    Check {
        /// Built-in model name or model file (.toml, .osim, .bioMod).
        model: String,
    },
    /// Import an OpenSim .osim or biorbd .bioMod model (or re-write a TOML model) as an
    /// anatomik TOML model file.
    Convert {
        /// The model file (.osim, .bioMod, .toml).
        input: PathBuf,
        /// The TOML file to write.
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn run(cmd: ModelCommand) -> Result<ExitCode> {
    match cmd {
        ModelCommand::Check { model } => {
            let m = load_model(&model, "model check")?;
            outln!("{}: valid", m.source);
            for w in &m.warnings {
                outln!("warning: {w}");
            }
            print_tree(&m.figure)?;
            Ok(ExitCode::SUCCESS)
        }
        ModelCommand::Convert { input, out } => {
            let (file, warnings) = read_model_file(&input)
                .with_context(|| format!("importing {}", input.display()))?;
            // Validate before writing, so that a written file always loads.
            let (fig, built) = file.build(&input.display().to_string()).with_context(|| {
                format!("validating the model imported from {}", input.display())
            })?;
            for w in warnings.iter().chain(&built) {
                errln!("warning: {w}");
            }
            let header = format!(
                "# anatomik model converted from {} by `anatomik model convert`.\n\
                 # Units: radians and metres. See docs/formats.md for the mapping.\n\n",
                input.display()
            );
            std::fs::write(&out, header + &file.to_toml())
                .with_context(|| format!("writing {}", out.display()))?;
            outln!(
                "{} → {}: {} links, {} coordinates, {} markers, {} warnings",
                input.display(),
                out.display(),
                fig.links().len(),
                fig.nq(),
                fig.markers().len(),
                warnings.len() + built.len()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn range(c: &anatomik::model::Coordinate) -> String {
    let f = |v: f64| match c.quantity {
        Quantity::Angle if v.is_finite() => format!("{:.1}°", v / DEG),
        Quantity::Length if v.is_finite() => format!("{v:.3} m"),
        _ => "∞".into(),
    };
    if c.range.0.is_infinite() && c.range.1.is_infinite() {
        "unbounded".into()
    } else if c.clamped {
        format!("[{}, {}]", f(c.range.0), f(c.range.1))
    } else {
        format!("[{}, {}] (not enforced)", f(c.range.0), f(c.range.1))
    }
}

/// Indentation stops growing at this depth (real models reach 46, the biorbd walker; a
/// 16 000-link chain would otherwise print 16 000² spaces); deeper links show their depth.
const MAX_INDENT_DEPTH: usize = 100;

fn print_tree(fig: &Figure) -> Result<()> {
    let sec = fig.secondary_motions().count();
    outln!(
        "figure {:?}: {} links, {} primary coordinates, {} motions ({} secondary), {} markers",
        fig.name(),
        fig.links().len(),
        fig.nq(),
        fig.motions().len(),
        sec,
        fig.markers().len()
    );
    outln!(
        "lab frame: {} ({})",
        fig.lab_frame().name(),
        match fig.lab_frame() {
            anatomik::model::LabFrame::YUp =>
                "trials are rotated into the Y-up world by their up axis",
            anatomik::model::LabFrame::AsRecorded => "trial coordinates are used as recorded",
        }
    );
    let n = fig.links().len();
    // Children, markers and coordinates per link, gathered once (O(links + markers)).
    let mut children: Vec<Vec<LinkId>> = vec![Vec::new(); n];
    let mut roots = Vec::new();
    for (i, l) in fig.links().iter().enumerate() {
        match l.parent {
            Some(p) => children[p.index()].push(LinkId(i as u32)),
            None => roots.push(LinkId(i as u32)),
        }
    }
    let mut markers: Vec<Vec<&str>> = vec![Vec::new(); n];
    for m in fig.markers() {
        markers[m.link.index()].push(m.name.as_str());
    }
    let mut coordinates: Vec<Vec<&anatomik::model::Coordinate>> = vec![Vec::new(); n];
    for c in fig.coordinates() {
        coordinates[c.joint.index()].push(c);
    }
    // Depth-first, parents before children, children in link order; an explicit stack, so
    // that a deep chain cannot overflow the call stack.
    let mut stack: Vec<(LinkId, usize)> = roots.iter().rev().map(|&r| (r, 0)).collect();
    while let Some((link, depth)) = stack.pop() {
        print_link(
            fig,
            link,
            depth,
            &markers[link.index()],
            &coordinates[link.index()],
        )?;
        stack.extend(children[link.index()].iter().rev().map(|&c| (c, depth + 1)));
    }
    Ok(())
}

fn print_link(
    fig: &Figure,
    link: LinkId,
    depth: usize,
    markers: &[&str],
    coordinates: &[&anatomik::model::Coordinate],
) -> Result<()> {
    let l = &fig.links()[link.index()];
    let j = &fig.joints()[link.index()];
    let pad = "  ".repeat(depth.min(MAX_INDENT_DEPTH));
    let deep = if depth > MAX_INDENT_DEPTH {
        format!("[depth {depth}] ")
    } else {
        String::new()
    };
    outln!(
        "{pad}{deep}{} (joint {}){}",
        l.name,
        j.name,
        if markers.is_empty() {
            String::new()
        } else {
            format!("  markers: {}", markers.join(" "))
        }
    );
    for c in coordinates {
        outln!(
            "{pad}    coordinate {} {}{}",
            c.name,
            range(c),
            if c.locked { " locked" } else { "" }
        );
    }
    for d in fig.dependents().iter().filter(|d| d.joint == link) {
        outln!(
            "{pad}    coupled coordinate {}: {} in {} (not solved for)",
            d.name,
            d.law.kind_name(),
            fig.coordinates()[d.independent.index()].name
        );
    }
    for m in fig.joint_motions(link) {
        let what = match &m.kind {
            MotionKind::Spherical { .. } => "spherical rotation (rotation vector)".to_string(),
            MotionKind::Scalar { geometry, driver } => {
                let g = match geometry {
                    Geometry::Rotation(s) => format!(
                        "rotation about [{:.3}, {:.3}, {:.3}]{}",
                        s.axis.x,
                        s.axis.y,
                        s.axis.z,
                        if s.pitch != 0.0 {
                            format!(" pitch {:.4} m/rad", s.pitch)
                        } else {
                            String::new()
                        }
                    ),
                    Geometry::Translation(a) => {
                        format!("translation along [{:.3}, {:.3}, {:.3}]", a.x, a.y, a.z)
                    }
                    Geometry::Helical(t) => {
                        let (a, b) = t.domain();
                        format!(
                            "helical axis table, {} steps over [{:.1}°, {:.1}°]",
                            t.steps().len(),
                            a / DEG,
                            b / DEG
                        )
                    }
                };
                let d = match driver {
                    Driver::Coordinate(c) => {
                        format!("primary {}", fig.coordinates()[c.index()].name)
                    }
                    Driver::Coupled { coordinate, law } => {
                        let kind = law.kind_name();
                        format!(
                            "secondary, {kind} in {}",
                            fig.coordinates()[coordinate.index()].name
                        )
                    }
                };
                format!("{g}; {d}")
            }
        };
        outln!("{pad}    motion {}: {what}", m.name);
    }
    Ok(())
}
