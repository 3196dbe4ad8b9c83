//! Pictures of the belief and of campaigns, as PNG, with plotters and a bundled font
//! (DejaVu Sans, Bitstream Vera licence: `assets/fonts/LICENSE-DejaVu.txt`), so that no
//! system font library is needed.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ddafs_core::{Bounds, ConvexPolygon, Point2, Pose2};
use plotters::prelude::*;
use plotters::style::FontStyle;

use super::replay::{CloudFrame, GridFrame, LogContents};
use super::RecordError;
use crate::campaign::CampaignSummary;

/// The bundled font (DejaVu Sans).
pub const PLOT_FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

const FONT: &str = "sans-serif";

fn register(path: &Path) -> Result<(), RecordError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE
        .get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, PLOT_FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(RecordError::Plot {
            path: path.to_path_buf(),
            reason: "the bundled font did not load".into(),
        })
    }
}

/// What is drawn under a belief: the table, the object, the sweeps and contacts.
#[derive(Clone, Debug)]
pub struct PlotScene {
    /// The table (the plot's extent).
    pub table: Bounds,
    /// The object polygon, in its own frame.
    pub shape: ConvexPolygon,
    /// The true pose, if known.
    pub truth: Option<Pose2>,
    /// The estimate (yaw meaningful only with `yaw_known`).
    pub estimate: Option<Pose2>,
    /// Whether the estimate has a yaw (S2) or is a position only (S1).
    pub yaw_known: bool,
    /// Executed sweeps (start, end).
    pub sweeps: Vec<(Point2, Point2)>,
    /// Contact points.
    pub contacts: Vec<Point2>,
}

impl PlotScene {
    /// The scene of a recorded log up to `t_ns` (every sweep logged at or before it).
    pub fn from_log(log: &LogContents, t_ns: u64) -> Result<Self, RecordError> {
        let Some(setup) = &log.setup else {
            return Err(RecordError::MissingSetup {
                path: log.path.clone(),
                what: "the table and object (plots need /ddafs/setup)",
            });
        };
        let err = |source| RecordError::Estimator {
            path: log.path.clone(),
            source,
        };
        let table = Bounds::new(
            setup.table[0],
            setup.table[1],
            setup.table[2],
            setup.table[3],
        )
        .map_err(err)?;
        let shape = ConvexPolygon::new(
            setup
                .shape
                .iter()
                .map(|v| Point2::new(v[0], v[1]))
                .collect(),
        )
        .map_err(err)?;
        let obs: Vec<_> = log
            .observations
            .iter()
            .filter(|(t, _)| *t <= t_ns)
            .map(|(_, o)| o)
            .collect();
        let est = log
            .estimates
            .iter()
            .rfind(|(t, _)| *t <= t_ns)
            .map(|(_, e)| e);
        Ok(Self {
            table,
            shape,
            truth: setup.truth.map(|t| Pose2 {
                x: t[0],
                y: t[1],
                yaw: t[2],
            }),
            estimate: est.map(|e| Pose2 {
                x: e.x,
                y: e.y,
                yaw: e.yaw.unwrap_or(0.0),
            }),
            yaw_known: est.is_some_and(|e| e.yaw.is_some()),
            sweeps: obs
                .iter()
                .map(|o| {
                    (
                        Point2::new(o.travelled.start[0], o.travelled.start[1]),
                        Point2::new(o.travelled.end[0], o.travelled.end[1]),
                    )
                })
                .collect(),
            contacts: obs
                .iter()
                .filter_map(|o| o.contact.map(|c| Point2::new(c.point[0], c.point[1])))
                .collect(),
        })
    }
}

/// A perceptual colour ramp (viridis, 5 stops) at `t` in [0, 1].
fn ramp(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let l = |u: f64, v: f64| (u + (v - u) * f).round() as u8;
    RGBColor(l(a.0, b.0), l(a.1, b.1), l(a.2, b.2))
}

fn outline(shape: &ConvexPolygon, pose: &Pose2) -> Vec<(f64, f64)> {
    let mut v: Vec<(f64, f64)> = shape
        .vertices()
        .iter()
        .map(|p| {
            let w = pose.transform_point(p);
            (w.x, w.y)
        })
        .collect();
    if let Some(first) = v.first().copied() {
        v.push(first);
    }
    v
}

fn plot_err(path: &Path) -> impl Fn(String) -> RecordError + '_ {
    move |reason| RecordError::Plot {
        path: path.to_path_buf(),
        reason,
    }
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw_scene(chart: &mut Chart<'_, '_>, scene: &PlotScene) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<_>| x.to_string();
    chart
        .draw_series(scene.sweeps.iter().map(|(a, b)| {
            PathElement::new(
                vec![(a.x, a.y), (b.x, b.y)],
                RGBColor(40, 60, 200).mix(0.7).stroke_width(2),
            )
        }))
        .map_err(e)?;
    chart
        .draw_series(
            scene
                .contacts
                .iter()
                .map(|c| Circle::new((c.x, c.y), 4, RED.filled())),
        )
        .map_err(e)?;
    if let Some(t) = &scene.truth {
        chart
            .draw_series(std::iter::once(PathElement::new(
                outline(&scene.shape, t),
                GREEN.stroke_width(2),
            )))
            .map_err(e)?
            .label("true object")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN.stroke_width(2)));
    }
    if let Some(est) = &scene.estimate {
        if scene.yaw_known {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    outline(&scene.shape, est),
                    RGBColor(255, 140, 0).stroke_width(2),
                )))
                .map_err(e)?
                .label("estimate")
                .legend(|(x, y)| {
                    PathElement::new(
                        vec![(x, y), (x + 20, y)],
                        RGBColor(255, 140, 0).stroke_width(2),
                    )
                });
        } else {
            chart
                .draw_series(std::iter::once(Cross::new(
                    (est.x, est.y),
                    8,
                    RGBColor(255, 140, 0).stroke_width(3),
                )))
                .map_err(e)?;
        }
    }
    Ok(())
}

fn chart_on<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    title: &str,
    b: Bounds,
) -> Result<Chart<'a, 'b>, String> {
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(b.x_min()..b.x_max(), b.y_min()..b.y_max())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style((FONT, 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(chart)
}

/// S1's grid posterior as a heat map (probability relative to the largest), with the
/// sweeps, the contacts, the true object and the estimate.
pub fn plot_grid(path: &Path, grid: &GridFrame, scene: &PlotScene) -> Result<(), RecordError> {
    register(path)?;
    let err = plot_err(path);
    let draw = || -> Result<(), String> {
        let root = BitMapBackend::new(path, (800, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = chart_on(&root, "S1 grid posterior", scene.table)?;
        let max = grid
            .probabilities
            .iter()
            .copied()
            .fold(0.0f32, f32::max)
            .max(f32::MIN_POSITIVE) as f64;
        let [ox, oy] = grid.origin;
        let [dx, dy] = grid.cell;
        chart
            .draw_series(
                grid.probabilities
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| **p > 0.0)
                    .map(|(i, p)| {
                        let (ix, iy) = ((i % grid.nx) as f64, (i / grid.nx) as f64);
                        let x0 = ox + ix * dx;
                        let y0 = oy + iy * dy;
                        Rectangle::new(
                            [(x0, y0), (x0 + dx, y0 + dy)],
                            ramp((*p as f64 / max).sqrt()).filled(),
                        )
                    }),
            )
            .map_err(|e| e.to_string())?;
        draw_scene(&mut chart, scene)?;
        chart
            .configure_series_labels()
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    };
    draw().map_err(err)
}

/// S2's particles coloured by weight (relative to the largest), with the true and
/// estimated object outlines, the sweeps and the contacts. The view is the table.
pub fn plot_particles(
    path: &Path,
    cloud: &CloudFrame,
    scene: &PlotScene,
) -> Result<(), RecordError> {
    register(path)?;
    let err = plot_err(path);
    let draw = || -> Result<(), String> {
        let root = BitMapBackend::new(path, (800, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let view = particle_view(cloud, scene);
        let mut chart = chart_on(&root, "S2 particles, colour = weight / max (viridis)", view)?;
        let max = cloud
            .points
            .iter()
            .map(|p| p[3])
            .fold(0.0f32, f32::max)
            .max(f32::MIN_POSITIVE) as f64;
        let mut pts: Vec<&[f32; 4]> = cloud.points.iter().collect();
        // Heavy particles on top.
        pts.sort_by(|a, b| a[3].total_cmp(&b[3]));
        chart
            .draw_series(pts.iter().map(|p| {
                Circle::new(
                    (p[0] as f64, p[1] as f64),
                    3,
                    ramp(p[3] as f64 / max).filled(),
                )
            }))
            .map_err(|e| e.to_string())?;
        draw_scene(&mut chart, scene)?;
        chart
            .configure_series_labels()
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    };
    draw().map_err(err)
}

/// A square view around the particles and the object outlines, within the table.
fn particle_view(cloud: &CloudFrame, scene: &PlotScene) -> Bounds {
    let mut pts: Vec<(f64, f64)> = cloud
        .points
        .iter()
        .map(|p| (p[0] as f64, p[1] as f64))
        .collect();
    for pose in scene.truth.iter().chain(scene.estimate.iter()) {
        pts.extend(outline(&scene.shape, pose));
    }
    let fin = pts.iter().filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in fin {
        x0 = x0.min(p.0);
        y0 = y0.min(p.1);
        x1 = x1.max(p.0);
        y1 = y1.max(p.1);
    }
    let t = scene.table;
    if x0 > x1 || y0 > y1 {
        return t;
    }
    let half = 0.5 * (x1 - x0).max(y1 - y0) + 0.05;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    Bounds::new(
        (cx - half).max(t.x_min()),
        (cy - half).max(t.y_min()),
        (cx + half).min(t.x_max()),
        (cy + half).min(t.y_max()),
    )
    .unwrap_or(t)
}

/// The pictures of a recorded episode in `dir`: `grid.png` (the last S1 grid, if any) and
/// `particles.png` (the last S2 cloud, if any). Returns the files written.
pub fn plot_episode(log: &LogContents, dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
    std::fs::create_dir_all(dir).map_err(|source| RecordError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut out = Vec::new();
    if let Some(g) = log.grids.last() {
        let p = dir.join("grid.png");
        plot_grid(&p, g, &PlotScene::from_log(log, g.t_ns)?)?;
        out.push(p);
    }
    if let Some(c) = log.clouds.last() {
        let p = dir.join("particles.png");
        plot_particles(&p, c, &PlotScene::from_log(log, c.t_ns)?)?;
        out.push(p);
    }
    Ok(out)
}

/// The campaign's error histograms (the paper's Fig. 8/9): one row per cell (table,
/// particle count, mode), translation error in mm on the left, yaw error in degrees on
/// the right, on common axes (0–30; larger errors in the last bin), with the 5 mm / 5°
/// success thresholds in red.
pub fn plot_campaign_histograms(path: &Path, summary: &CampaignSummary) -> Result<(), RecordError> {
    register(path)?;
    let err = plot_err(path);
    if summary.cells.is_empty() {
        return Err(err("the campaign has no cells".into()));
    }
    let rows = summary.cells.len();
    let draw = || -> Result<(), String> {
        let root = BitMapBackend::new(path, (1000, (180 * rows + 60) as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let root = root
            .titled(
                &format!("{}: error histograms per particle count", summary.preset),
                (FONT, 22),
            )
            .map_err(|e| e.to_string())?;
        let areas = root.split_evenly((rows, 2));
        const BINS: usize = 20;
        for (r, cell) in summary.cells.iter().enumerate() {
            let et: Vec<f64> = cell.error_samples.iter().map(|e| e[0] * 1e3).collect();
            let ey: Vec<f64> = cell
                .error_samples
                .iter()
                .map(|e| e[1].to_degrees())
                .collect();
            for (c, (vals, unit, thr, hi)) in [
                (&et, "translation error (mm; last bin: ≥ 28.5)", 5.0, 30.0),
                (&ey, "yaw error (deg; last bin: ≥ 28.5)", 5.0, 30.0),
            ]
            .into_iter()
            .enumerate()
            {
                let area = &areas[2 * r + c];
                // A common axis for every row; larger errors go into the last bin.
                let max = hi;
                let w = max / BINS as f64;
                let mut counts = [0usize; BINS];
                for v in vals.iter() {
                    let k = ((v / w).floor().max(0.0) as usize).min(BINS - 1);
                    counts[k] += 1;
                }
                let top = counts.iter().copied().max().unwrap_or(0).max(1) as f64;
                let title = format!(
                    "{:.0} m, {} particles, {}: {}",
                    cell.table_m, cell.particles, cell.mode, unit
                );
                let mut chart = ChartBuilder::on(area)
                    .caption(title, (FONT, 14))
                    .margin(6)
                    .x_label_area_size(24)
                    .y_label_area_size(36)
                    .build_cartesian_2d(0.0..max, 0.0..top * 1.1)
                    .map_err(|e| e.to_string())?;
                chart
                    .configure_mesh()
                    .disable_x_mesh()
                    .y_label_formatter(&|v| format!("{v:.0}"))
                    .label_style((FONT, 11))
                    .draw()
                    .map_err(|e| e.to_string())?;
                chart
                    .draw_series(counts.iter().enumerate().map(|(k, n)| {
                        let x0 = k as f64 * w;
                        Rectangle::new(
                            [(x0, 0.0), (x0 + w * 0.95, *n as f64)],
                            RGBColor(70, 110, 180).filled(),
                        )
                    }))
                    .map_err(|e| e.to_string())?;
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(thr, 0.0), (thr, top * 1.1)],
                        RED.stroke_width(1),
                    )))
                    .map_err(|e| e.to_string())?;
            }
        }
        root.present().map_err(|e| e.to_string())
    };
    draw().map_err(err)
}
