//! What `pixor verify` found: per frame and stage, as a table or as JSON.

use std::fmt::Write as _;

use pixor_verify::{detections, maps, DetectionsReport, MapReport, VoxelReport};
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    Input,
    Voxels,
    Network,
    Detections,
    /// A self-contained export's own voxelizer and decoder, run whole.
    #[serde(rename = "graph-stages")]
    GraphStages,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Input => "input",
            Stage::Voxels => "voxels",
            Stage::Network => "network",
            Stage::Detections => "detections",
            Stage::GraphStages => "graph-stages",
        }
    }
}

#[derive(Debug, Serialize)]
pub struct NetworkReport {
    /// Both runtimes got the same input tensor, bit for bit.
    pub same_input: bool,
    pub cls: MapReport,
    pub reg: MapReport,
    pub ok: bool,
}

#[derive(Debug, Serialize)]
pub struct FrameReport {
    pub frame: String,
    pub path: String,
    /// Why a stage could not run at all (an unreadable file, the reference failing),
    /// prefixed with the stage.
    pub error: Option<String>,
    pub voxels: Option<VoxelReport>,
    pub network: Option<NetworkReport>,
    pub detections: Option<DetectionsReport>,
    /// A self-contained export's stages in the reference runtime.
    pub graph_stages: Option<super::graph_stages::StagesReport>,
    pub failed_stages: Vec<Stage>,
}

#[derive(Debug, Serialize)]
pub struct Tolerances {
    pub voxels: &'static str,
    pub map_atol: f32,
    pub map_rtol: f32,
    pub match_iou: f64,
    pub score_tol: f64,
    pub centre_tol_m: f64,
    /// A self-contained export's decoded boxes against the runtime's decoder.
    pub graph_decode_tol: f64,
    /// Its voxelizer's mean reflectance in a runtime without float64.
    pub graph_mean_ulps_float32_runtime: u32,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            voxels: "bit-exact",
            map_atol: maps::ATOL,
            map_rtol: maps::RTOL,
            match_iou: detections::MATCH_IOU,
            score_tol: detections::SCORE_TOL,
            centre_tol_m: detections::CENTRE_TOL_M,
            graph_decode_tol: super::graph_stages::DECODE_TOL,
            graph_mean_ulps_float32_runtime: super::graph_stages::FLOAT32_RUNTIME_MEAN_ULPS,
        }
    }
}

#[derive(Debug, Serialize)]
pub struct VerifyReport {
    pub model: String,
    pub ours: String,
    pub reference_runtime: String,
    pub voxel_reference: String,
    pub tolerances: Tolerances,
    pub frames: Vec<FrameReport>,
    pub ok: bool,
}

fn verdict(ok: bool) -> &'static str {
    if ok {
        "ok"
    } else {
        "FAIL"
    }
}

fn voxel_cell(v: &VoxelReport) -> String {
    match &v.shape_error {
        Some(e) => format!("FAIL {e}"),
        None => format!("{} {}/{}", verdict(v.ok), v.differing, v.cells),
    }
}

fn map_cell(m: &MapReport) -> String {
    format!(
        "{} {:.1e} ({:.1e})",
        verdict(m.ok),
        m.max_abs_diff,
        m.max_rel_diff
    )
}

fn detections_cell(d: &DetectionsReport) -> String {
    let ambiguous = d.ambiguous_ours + d.ambiguous_reference;
    let ties = if ambiguous > 0 {
        format!(" ({ambiguous} ambiguous)")
    } else {
        String::new()
    };
    format!(
        "{} {}={}{ties} {:.6} {:.1e} {:.1e}",
        verdict(d.ok),
        d.ours,
        d.reference,
        d.worst_iou,
        d.max_score_diff,
        d.max_centre_diff_m
    )
}

fn graph_stages_line(g: &super::graph_stages::StagesReport) -> String {
    let mut parts = vec![format!("graph stages {}", verdict(g.ok))];
    if let Some(v) = &g.voxels {
        let tolerated = if v.tolerated > 0 {
            format!(
                ", {} mean-reflectance value(s) within the float32 allowance",
                v.tolerated
            )
        } else {
            String::new()
        };
        parts.push(format!("voxelizer {}{tolerated}", voxel_cell(v)));
    }
    if let Some(d) = &g.decode {
        parts.push(format!(
            "decoder {} {} rows, scores {}, boxes max|Δ| {:.1e}",
            verdict(d.ok),
            d.rows,
            if d.scores_equal { "equal" } else { "differ" },
            d.max_box_diff
        ));
    }
    if let Some(e) = &g.error {
        parts.push(e.clone());
    }
    parts.join("; ")
}

impl VerifyReport {
    pub fn to_table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{}: {} against {}; voxels against {}",
            self.model, self.ours, self.reference_runtime, self.voxel_reference
        );
        let _ = writeln!(
            s,
            "{:<12} {:<22} {:<20} {:<20} boxes (ours=ref, worst IoU, score Δ, centre Δ m)",
            "frame", "voxels (differ/cells)", "cls max|Δ| (rel)", "reg max|Δ| (rel)"
        );
        for f in &self.frames {
            let voxels = f.voxels.as_ref().map(voxel_cell).unwrap_or_default();
            let (cls, reg) = f
                .network
                .as_ref()
                .map(|n| (map_cell(&n.cls), map_cell(&n.reg)))
                .unwrap_or_default();
            let boxes = f
                .detections
                .as_ref()
                .map(detections_cell)
                .unwrap_or_default();
            let _ = writeln!(
                s,
                "{:<12} {voxels:<22} {cls:<20} {reg:<20} {boxes}",
                f.frame
            );
            if let Some(n) = &f.network {
                if !n.same_input {
                    let _ = writeln!(
                        s,
                        "{:<12} FAIL the two runtimes were given different input tensors",
                        ""
                    );
                }
            }
            if let Some(e) = &f.error {
                let _ = writeln!(s, "{:<12}   {e}", "");
            }
            if let Some(g) = &f.graph_stages {
                let _ = writeln!(s, "{:<12}   {}", "", graph_stages_line(g));
            }
            for d in f.voxels.iter().flat_map(|v| &v.first_differences) {
                let _ = writeln!(
                    s,
                    "{:<12}   cell c{} row {} col {}: ours {} reference {}",
                    "", d.channel, d.row, d.col, d.ours, d.reference
                );
            }
        }
        let t = &self.tolerances;
        let _ = writeln!(
            s,
            "tolerances: voxels {}; maps |Δ| ≤ {:.0e} + {:.0e} × max|ref|; boxes matched at IoU ≥ {}, score Δ ≤ {:.1e}, centre Δ ≤ {} m",
            t.voxels, t.map_atol, t.map_rtol, t.match_iou, t.score_tol, t.centre_tol_m
        );
        if self.frames.iter().any(|f| f.graph_stages.is_some()) {
            let _ = writeln!(
                s,
                "graph stages: the voxelizer bit-exact (mean reflectance within {} ulp where the runtime lacks float64), decoded boxes within {:.0e} of the runtime's decoder on the same maps",
                t.graph_mean_ulps_float32_runtime, t.graph_decode_tol
            );
        }
        let failed: Vec<String> = self
            .frames
            .iter()
            .filter(|f| !f.failed_stages.is_empty())
            .map(|f| {
                format!(
                    "{} ({})",
                    f.frame,
                    f.failed_stages
                        .iter()
                        .map(|s| s.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })
            .collect();
        if failed.is_empty() {
            let _ = writeln!(s, "all {} frame(s) pass every stage", self.frames.len());
        } else {
            let _ = writeln!(
                s,
                "{} of {} frame(s) fail: {}",
                failed.len(),
                self.frames.len(),
                failed.join("; ")
            );
        }
        s
    }
}
