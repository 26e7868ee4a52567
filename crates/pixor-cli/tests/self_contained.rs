//! Self-contained exports (`pixor export --with-preprocess --with-decode`): the graph run
//! as a whole by tract, onnxruntime and OpenVINO, each stage held to the runtime's own
//! voxelizer and decoder on the real frames and on awkward clouds (empty, one point,
//! nothing in range, points exactly on every ROI boundary), for both channel layouts and
//! the default model.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use pixor_config::DetectorConfig;
use pixor_runtime::{Candidate, Decoder, Kernels, Voxelizer};
use tract_onnx::prelude::*;

/// Metres and radians: the graph decodes in float32, the runtime in float64.
const DECODE_TOL: f64 = 1e-5;

fn pixor<S: AsRef<OsStr>>(args: &[S], ort: Option<&Path>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_pixor"));
    command.args(args).env_remove("ORT_DYLIB_PATH");
    if let Some(lib) = ort {
        command.env("ORT_DYLIB_PATH", lib);
    }
    command.output().unwrap()
}

fn run_ok<S: AsRef<OsStr>>(args: &[S], ort: Option<&Path>) {
    let o = pixor(args, ort);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `which` as a self-contained export in `dir`: "default" adds both stages to the
/// built-in model; a profile name exports it with seeded weights and BatchNorm statistics.
fn export(which: &str, dir: &Path) -> PathBuf {
    let out = dir.join(format!("{which}.full.onnx"));
    let root = pixor_testkit::workspace_root();
    let mut args: Vec<String> = vec!["export".into()];
    if which == "default" {
        args.extend([
            "--from-model".into(),
            root.join("models/pixor-sim.onnx").display().to_string(),
        ]);
    } else {
        args.extend([
            "--config".into(),
            root.join(format!("models/{which}.toml"))
                .display()
                .to_string(),
            "--seed".into(),
            "5".into(),
            "--random-bn-stats".into(),
            "6".into(),
        ]);
    }
    args.extend(["--with-preprocess", "--with-decode", "--out"].map(String::from));
    args.push(out.display().to_string());
    run_ok(&args, None);
    out
}

fn config_of(model: &Path) -> DetectorConfig {
    pixor_runtime::read_model_config(&std::fs::read(model).unwrap(), "model").unwrap()
}

/// Reflectances of columns whose float64 mean sits at or next to a float32 rounding
/// midpoint, kept where a division computed as a multiplication by the reciprocal
/// (tract's) gives another float32 than the contract's: these fail unless the graph
/// corrects its quotient.
fn midpoint_columns() -> Vec<Vec<f32>> {
    let mut columns = Vec::new();
    for i in 0..400u32 {
        let f = 0.05f32 + 0.00237 * i as f32;
        let step = f32::from_bits(f.to_bits() + 1) as f64 - f as f64;
        let midpoint = f as f64 + 0.5 * step;
        for count in [3usize, 5, 6, 7] {
            // count - 2 equal large values, a remainder on a finer grid, and a tiny value
            // that moves the mean by a fraction of a float64 step.
            let big = (1.3 * f64::from(f)) as f32;
            let rest = (midpoint * count as f64 - big as f64 * (count - 2) as f64) as f32;
            for k in 0..8 {
                let tiny = (midpoint * count as f64 * k as f64 * f64::EPSILON / 4.0) as f32;
                let mut values = vec![big; count - 2];
                values.extend([rest, tiny]);
                let sum = values.iter().fold(0.0f64, |s, &v| s + v as f64);
                let divided = (sum / count as f64) as f32;
                let by_reciprocal = (sum * (1.0 / count as f64)) as f32;
                if divided != by_reciprocal {
                    columns.push(values);
                }
            }
        }
    }
    assert!(
        columns.len() >= 10,
        "only {} columns tell the two apart",
        columns.len()
    );
    columns
}

/// Clouds no real sweep holds, as `(name, points)`.
fn awkward_clouds(config: &DetectorConfig) -> Vec<(String, Vec<[f32; 4]>)> {
    let (x, y, z) = (config.roi.x, config.roi.y, config.roi.z);
    let mid = |r: [f32; 2]| 0.5 * (r[0] + r[1]);
    let centre = [mid(x), mid(y), mid(z), 0.5];
    let mut boundary = Vec::new();
    for (axis, range) in [x, y, z].into_iter().enumerate() {
        for v in [
            range[0],
            range[0].next_down(),
            range[1],
            range[1].next_down(),
        ] {
            let mut p = centre;
            p[axis] = v;
            p[3] = 0.25 + 0.01 * boundary.len() as f32;
            boundary.push(p);
        }
    }
    // Columns whose means need the float64 sum and division: three points, and a
    // negative reflectance the contract allows.
    for r in [0.1, 0.7, 0.3] {
        boundary.push([mid(x), mid(y), mid(z), r]);
    }
    boundary.push([x[0] + 1.0, mid(y), mid(z), -0.3]);
    boundary.push([x[0] + 1.0, mid(y), mid(z), 0.2]);
    let res = config.resolution.xy;
    let columns = midpoint_columns();
    let midpoints: Vec<[f32; 4]> = columns
        .iter()
        .enumerate()
        .flat_map(|(i, values)| {
            let cx = x[0] + ((i % 100) as f32 + 0.5) * res;
            let cy = y[0] + ((i / 100) as f32 + 0.5) * res;
            values.iter().map(move |&r| [cx, cy, mid(z), r])
        })
        .collect();
    vec![
        ("midpoints".into(), midpoints),
        ("empty".into(), vec![]),
        ("one_point".into(), vec![centre]),
        (
            "out_of_range".into(),
            vec![
                [x[1] + 5.0, mid(y), mid(z), 0.3],
                [x[0] - 1.0, mid(y), mid(z), 0.3],
                [mid(x), y[1] + 1.0, mid(z), 0.3],
                [mid(x), mid(y), f32::NAN, 0.3],
                [f32::INFINITY, mid(y), mid(z), 0.3],
            ],
        ),
        ("boundaries".into(), boundary),
    ]
}

fn write_bin(path: &Path, points: &[[f32; 4]]) {
    let bytes: Vec<u8> = points
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(path, bytes).unwrap();
}

/// The awkward clouds of `config` (written into `dir`), then the real frames.
fn frames(config: &DetectorConfig, dir: &Path) -> Vec<PathBuf> {
    std::fs::create_dir_all(dir).unwrap();
    let mut frames: Vec<PathBuf> = awkward_clouds(config)
        .into_iter()
        .map(|(name, points)| {
            let path = dir.join(format!("{name}.bin"));
            write_bin(&path, &points);
            path
        })
        .collect();
    // The full sweeps (velodyne_reduced holds the same frames cropped).
    let real: Vec<PathBuf> = pixor_testkit::kitti_velodyne_files()
        .into_iter()
        .filter(|f| f.parent().is_some_and(|p| p.ends_with("velodyne")))
        .collect();
    assert!(!real.is_empty(), "no real frames");
    frames.extend(real);
    frames
}

fn yaw_gap(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

/// The whole graph in tract, inner tensors exposed: `[bev, cls, reg, scores, boxes]`.
fn tract_outputs(model: &Path, points: &[[f32; 4]]) -> Vec<Vec<f32>> {
    let n = points.len();
    let plan = tract_onnx::onnx()
        .model_for_path(model)
        .unwrap()
        .with_input_fact(0, f32::fact([n, 4]).into())
        .unwrap()
        .with_outputs_by_name(["bev", "cls", "reg", "scores", "boxes"])
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let flat: Vec<f32> = points.iter().flatten().copied().collect();
    let input = tract_ndarray::Array2::from_shape_vec((n, 4), flat).unwrap();
    plan.run(tvec!(input.into_tensor().into()))
        .unwrap()
        .iter()
        .map(|t| {
            t.try_as_plain_ram()
                .unwrap()
                .as_slice::<f32>()
                .unwrap()
                .to_vec()
        })
        .collect()
}

#[test]
fn tract_runs_the_self_contained_graph_bit_for_bit_with_the_runtime() {
    let dir = tempfile::tempdir().unwrap();
    let model = export("default", dir.path());
    let config = config_of(&model);
    let mut voxelizer = Voxelizer::new(&config, Kernels::Portable).unwrap();
    let decoder = Decoder::new(&config);
    let mut bev = voxelizer.tensor().unwrap();
    let mut candidates: Vec<Candidate> = Vec::new();
    for frame in frames(&config, &dir.path().join("clouds")) {
        let points = pixor_kitti::read_velodyne(&frame).unwrap();
        let outputs = tract_outputs(&model, &points);
        let [graph_bev, cls, reg, scores, boxes] = outputs.as_slice() else {
            panic!("five outputs")
        };
        voxelizer.voxelize(&points, &mut bev).unwrap();
        let same = graph_bev.len() == bev.as_slice().len()
            && graph_bev
                .iter()
                .zip(bev.as_slice())
                .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same {
            let plane = graph_bev.len() / config.channels.len();
            let differing: Vec<(usize, f32, f32)> = graph_bev
                .iter()
                .zip(bev.as_slice())
                .enumerate()
                .filter(|(_, (a, b))| a.to_bits() != b.to_bits())
                .map(|(i, (a, b))| (i / plane, *a, *b))
                .take(5)
                .collect();
            panic!(
                "{}: tract's bev differs from the runtime's voxelizer: (channel, graph, runtime) {differing:?}",
                frame.display()
            );
        }

        // Every cell passes: the decoder's candidates are the graph's K rows.
        decoder
            .decode(cls, reg, f32::NEG_INFINITY, &mut candidates)
            .unwrap();
        assert_eq!(candidates.len(), scores.len(), "{}", frame.display());
        for (i, c) in candidates.iter().enumerate() {
            let b: [f64; 5] = std::array::from_fn(|j| boxes[i * 5 + j] as f64);
            assert_eq!(
                c.score.to_bits(),
                scores[i].to_bits(),
                "{} row {i}",
                frame.display()
            );
            let gaps = [
                (c.bbox.x - b[0]).abs(),
                (c.bbox.y - b[1]).abs(),
                yaw_gap(c.bbox.yaw, b[2]),
                (c.bbox.w - b[3]).abs(),
                (c.bbox.l - b[4]).abs(),
            ];
            assert!(
                gaps.iter().all(|g| *g <= DECODE_TOL),
                "{} row {i}: {c:?} vs {b:?}",
                frame.display()
            );
        }
    }
}

#[test]
fn onnxruntime_and_openvino_run_the_self_contained_graph_as_the_runtime_does() {
    let (Some(python), Some(ort)) = (pixor_testkit::python(), pixor_testkit::ort_library()) else {
        return;
    };
    if !pixor_testkit::python_has(&python, "openvino") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // Either stage alone passes onnx's full checker too (the whole graphs are checked below).
    let default = pixor_testkit::workspace_root().join("models/pixor-sim.onnx");
    let partial: Vec<PathBuf> = ["--with-preprocess", "--with-decode"]
        .iter()
        .map(|flag| {
            let out = dir.path().join(format!("default{flag}.onnx"));
            let args = [
                OsStr::new("export"),
                "--from-model".as_ref(),
                default.as_os_str(),
                flag.as_ref(),
                "--out".as_ref(),
                out.as_os_str(),
            ];
            run_ok(&args, None);
            out
        })
        .collect();
    let check = "import onnx, sys\nfor p in sys.argv[1:]: onnx.checker.check_model(onnx.load(p), full_check=True)";
    let o = Command::new(&python)
        .args(["-c", check])
        .args(&partial)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for which in ["default", "pixor-kitti", "pixor-ph-kitti"] {
        let model = export(which, dir.path());
        let config = config_of(&model);
        let frames = frames(&config, &dir.path().join(format!("{which}-clouds")));
        // The runtime's voxelizer (tract) and its decoder on onnxruntime's maps.
        let dumps = [("tract", "dump"), ("ort", "candidates")].map(|(backend, what)| {
            let dump = dir.path().join(format!("{which}-{what}"));
            let mut args: Vec<&OsStr> = vec![
                "detect".as_ref(),
                "--backend".as_ref(),
                backend.as_ref(),
                "--model".as_ref(),
                model.as_os_str(),
                "--dump".as_ref(),
                dump.as_os_str(),
                "--out".as_ref(),
            ];
            let out = dump.join("detections");
            args.push(out.as_os_str());
            args.extend(frames.iter().map(|f| f.as_os_str()));
            run_ok(&args, Some(&ort));
            dump
        });
        let mut args: Vec<&OsStr> = vec!["--model".as_ref(), model.as_os_str()];
        args.extend(
            [
                "--runtime",
                "onnxruntime",
                "--runtime",
                "openvino",
                "--dump",
            ]
            .map(OsStr::new),
        );
        args.push(dumps[0].as_os_str());
        args.push("--candidates".as_ref());
        args.push(dumps[1].as_os_str());
        args.extend(frames.iter().map(|f| f.as_os_str()));
        let report = pixor_testkit::run_tool(&python, "check_self_contained.py", &args);
        assert!(report.trim_end().ends_with("OK"), "{report}");
        assert_eq!(
            report
                .lines()
                .filter(|l| l.ends_with(" ok") || l.contains(" ok ("))
                .count(),
            2 * frames.len(),
            "{report}"
        );
        eprintln!("{report}");
    }
}

#[test]
fn the_runtime_takes_out_exactly_the_plain_export_and_refuses_broken_stages() {
    use prost::Message;
    use tract_onnx::pb;
    let dir = tempfile::tempdir().unwrap();
    let default = pixor_testkit::workspace_root().join("models/pixor-sim.onnx");
    let plain = std::fs::read(&default).unwrap();
    for flags in [
        &["--with-preprocess"][..],
        &["--with-decode"][..],
        &["--with-preprocess", "--with-decode"][..],
    ] {
        let out = dir.path().join("m.onnx");
        let mut args = vec![
            OsStr::new("export"),
            "--from-model".as_ref(),
            default.as_os_str(),
        ];
        args.extend(flags.iter().map(OsStr::new));
        args.extend(["--out".as_ref(), out.as_os_str()]);
        run_ok(&args, None);
        let bytes = std::fs::read(&out).unwrap();
        let (stages, network) = pixor_runtime::network_of(&bytes, "m.onnx").unwrap();
        assert!(!stages.is_network_only());
        assert!(
            network.as_ref() == plain.as_slice(),
            "{flags:?}: not the plain export's bytes"
        );
    }
    let full = std::fs::read(dir.path().join("m.onnx")).unwrap();
    let broken = |edit: &dyn Fn(&mut pb::ModelProto)| {
        let mut model = pb::ModelProto::decode(full.as_slice()).unwrap();
        edit(&mut model);
        let bytes = model.encode_to_vec();
        pixor_runtime::network_of(&bytes, "m.onnx")
            .map(|(stages, _)| stages)
            .expect_err("refused")
            .to_string()
    };
    let e = broken(&|m| {
        m.graph
            .as_mut()
            .unwrap()
            .node
            .retain(|n| n.name != pixor_config::BEV_NODE)
    });
    assert!(
        e.contains(pixor_config::BEV_NODE) && e.starts_with("m.onnx: "),
        "{e}"
    );
    let e = broken(&|m| {
        let stages = m
            .metadata_props
            .iter_mut()
            .find(|p| p.key == pixor_config::STAGES_KEY)
            .unwrap();
        stages.value = "decode,network".into();
    });
    assert!(e.contains(pixor_config::STAGES_KEY), "{e}");
    let e = broken(&|m| {
        let graph = m.graph.as_mut().unwrap();
        let stage_tensor = graph
            .node
            .iter()
            .find(|n| n.name.starts_with(pixor_config::PREPROCESS_PREFIX))
            .unwrap()
            .output[0]
            .clone();
        let network = graph
            .node
            .iter_mut()
            .find(|n| !n.name.starts_with("pixor_"))
            .unwrap();
        network.input[0] = stage_tensor;
    });
    assert!(e.contains("which only a stage writes"), "{e}");
}

/// The decoder stage alone, cut out of a `--with-decode` export: inputs `cls`, `reg`.
fn decoder_graph(dir: &Path) -> (PathBuf, DetectorConfig) {
    use prost::Message;
    use tract_onnx::pb;
    let tiny = pixor_testkit::workspace_root().join("tests/golden/pixor-tiny.toml");
    let model = dir.join("tiny.decode.onnx");
    let args = [
        OsStr::new("export"),
        "--config".as_ref(),
        tiny.as_os_str(),
        "--with-decode".as_ref(),
        "--out".as_ref(),
        model.as_os_str(),
    ];
    run_ok(&args, None);
    let config = config_of(&model);
    let mut proto = pb::ModelProto::decode(std::fs::read(&model).unwrap().as_slice()).unwrap();
    let graph = proto.graph.as_mut().unwrap();
    graph
        .node
        .retain(|n| n.name.starts_with(pixor_config::DECODE_PREFIX));
    let (h, w) = config.output_hw();
    let input = |name: &str, channels: i64| pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: pb::tensor_proto::DataType::Float as i32,
                shape: Some(pb::TensorShapeProto {
                    dim: [1, channels, h as i64, w as i64]
                        .map(|d| pb::tensor_shape_proto::Dimension {
                            value: Some(pb::tensor_shape_proto::dimension::Value::DimValue(d)),
                            ..Default::default()
                        })
                        .to_vec(),
                }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    };
    graph.input = vec![input("cls", 1), input("reg", 6)];
    let cut = dir.join("decoder.onnx");
    std::fs::write(&cut, proto.encode_to_vec()).unwrap();
    (cut, config)
}

#[test]
fn the_decoder_stage_orders_ties_handles_nan_and_every_quadrant_as_the_runtime() {
    let dir = tempfile::tempdir().unwrap();
    let (model, config) = decoder_graph(dir.path());
    assert_eq!(
        (config.target_mean, config.target_std),
        ([0.0; 6], [1.0; 6]),
        "reg is v itself"
    );
    let (h, w) = config.output_hw();
    let cells = h * w;
    let k = config.pre_nms_top_k.min(cells);
    let plan = tract_onnx::onnx()
        .model_for_path(&model)
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    // Scores: few distinct values, so ties everywhere and at the cut; a NaN among the best.
    let mut cls: Vec<f32> = (0..cells)
        .map(|i| [0.1, 0.3, 0.3, 0.7, 0.3][i % 5])
        .collect();
    cls[7] = f32::NAN;
    cls[11] = 1.0;
    // Headings in every quadrant, on both axes and at the origin, zeros of both signs.
    let directions = [
        (1.0, 0.5),
        (-1.0, 0.5),
        (-1.0, -0.5),
        (1.0, -0.5),
        (0.0, 1.0),
        (-0.0, 1.0),
        (0.0, -1.0),
        (-0.0, -1.0),
        (-1.0, 0.0),
        (-1.0, -0.0),
        (1.0, -0.0),
        (0.0, 0.0),
        (-0.0, 0.0),
        (0.0, -0.0),
        (-0.0, -0.0),
        (1e-30, 3.0),
    ];
    let mut reg = vec![0.0f32; 6 * cells];
    for cell in 0..cells {
        let (cos, sin) = directions[cell % directions.len()];
        reg[cell] = cos;
        reg[cells + cell] = sin;
        reg[2 * cells + cell] = 0.01 * (cell % 13) as f32 - 0.05;
        reg[3 * cells + cell] = -0.02 * (cell % 7) as f32;
        reg[4 * cells + cell] = 0.5;
        reg[5 * cells + cell] = 1.3;
    }
    let tensor = |data: &[f32], c: usize| {
        tract_ndarray::Array4::from_shape_vec((1, c, h, w), data.to_vec())
            .unwrap()
            .into_tensor()
    };
    let outputs = plan
        .run(tvec!(tensor(&cls, 1).into(), tensor(&reg, 6).into()))
        .unwrap();
    let scores = outputs[0]
        .try_as_plain_ram()
        .unwrap()
        .as_slice::<f32>()
        .unwrap()
        .to_vec();
    let boxes = outputs[1]
        .try_as_plain_ram()
        .unwrap()
        .as_slice::<f32>()
        .unwrap()
        .to_vec();
    let mut candidates = Vec::new();
    Decoder::new(&config)
        .decode(&cls, &reg, f32::NEG_INFINITY, &mut candidates)
        .unwrap();
    assert_eq!(scores.len(), k);
    assert_eq!(candidates.len(), k, "the NaN cell is not among them");
    for (i, c) in candidates.iter().enumerate() {
        assert_eq!(c.score.to_bits(), scores[i].to_bits(), "row {i}");
        let b = &boxes[5 * i..5 * i + 5];
        // The yaw exactly where the runtime's float64 atan2 gives a float32 value.
        assert_eq!(c.bbox.yaw as f32, b[2], "row {i} (cell {}): yaw", c.cell);
        for (j, v) in [c.bbox.x, c.bbox.y, c.bbox.yaw, c.bbox.w, c.bbox.l]
            .into_iter()
            .enumerate()
        {
            assert!(
                (v - b[j] as f64).abs() <= DECODE_TOL,
                "row {i} field {j}: {v} vs {}",
                b[j]
            );
        }
    }
}
