//! The network's first convolutions computed from the occupied BEV cells alone.
//!
//! A PIXOR input is about 98% empty, and its first two layers are dense 3×3
//! convolutions at full resolution (11 G multiply-accumulates at the paper's size, a
//! quarter of the network). When the exported graph starts with one or two
//! `Conv 3×3 (stride 1, pad 1) → [BatchNormalization] → Relu` units, [`SparseStem`]
//! takes them out of tract's plan: far from any point, layer k's output is a per-channel
//! constant (its background), so only cells within distance k of an occupied cell, and
//! the border where zero padding meets the background, are computed, from the occupied
//! cells' non-zero channels. Both output buffers persist across frames and only the
//! cells the previous frame changed are put back. tract then starts at the last
//! ReLU's output.
//!
//! The exported ONNX is untouched: this is derived from it at load time, and `pixor
//! verify` checks the result against onnxruntime running the whole graph.

mod activity;
pub(crate) mod pattern;

use pixor_config::DetectorConfig;
use rayon::prelude::*;
use tract_onnx::pb;

use crate::pipeline::voxelize::VoxelColumns;

use crate::kernels::simd::{dispatch, Simd, WithSimd};
use crate::kernels::stem_accumulate::{
    accumulate, accumulate_cells, accumulate_portable, group_cells,
};
use crate::options::Kernels;
use activity::Activity;
use pattern::StemLayer;

#[derive(Debug, Clone)]
pub struct SparseStem {
    layers: Vec<StemLayer>,
    rows: usize,
    columns: usize,
    /// Per layer, its output where its input is its own background (the first layer's
    /// input background is zero).
    background: Vec<Vec<f32>>,
    /// The first layer's output, channels last, when a second layer reads it.
    hidden: Vec<f32>,
    /// Per cell, 1 + the index of its occupied column this frame, or 0.
    slots: Vec<u32>,
    /// This frame's occupied columns: (cell, range of `values`).
    occupied: Vec<(u32, u32, u32)>,
    /// The non-zero (channel, value)s of the occupied columns.
    values: Vec<(u32, f32)>,
    activity: Activity,
    /// The kernel path of the multiply-accumulate.
    isa: Kernels,
    /// What the last frame computed, per layer: the cells to put back.
    previous: Vec<Vec<u32>>,
    scratch: Vec<f32>,
}

/// The grid's cells split into contiguous ranges, a few per thread, for the parallel
/// writes: a range's cells are one slice of each plane (and of the hidden layer).
fn cell_ranges(cells: usize) -> Vec<std::ops::Range<usize>> {
    let pieces = (rayon::current_num_threads() * 4).clamp(1, cells.max(1));
    (0..pieces)
        .map(|p| p * cells / pieces..(p + 1) * cells / pieces)
        .collect()
}

/// One range of cells' share of a layer's writes.
struct RangeCells<'a> {
    range: &'a std::ops::Range<usize>,
    /// The cells the last frame computed, which go back to `background`.
    previous: &'a [u32],
    /// This frame's cells; cell `active[i]`'s values are `scratch[i * width..][..width]`.
    active: &'a [u32],
    background: &'a [f32],
    scratch: &'a [f32],
    width: usize,
}

impl RangeCells<'_> {
    /// Calls `write(cell - range.start, values)` for the previous cells in the range (the
    /// background), then for this frame's (their values), so that this frame's win.
    fn write(&self, mut write: impl FnMut(usize, &[f32])) {
        let inside = |cell: u32| self.range.contains(&(cell as usize));
        for &cell in self.previous.iter().filter(|&&c| inside(c)) {
            write(cell as usize - self.range.start, self.background);
        }
        for (i, &cell) in self.active.iter().enumerate().filter(|&(_, &c)| inside(c)) {
            write(
                cell as usize - self.range.start,
                &self.scratch[i * self.width..(i + 1) * self.width],
            );
        }
    }
}

fn relu_in_place(v: &mut [f32]) {
    for x in v {
        *x = x.max(0.0);
    }
}

impl SparseStem {
    /// The stem of `proto`, or `None` when the graph does not start with the pattern
    /// (the dense graph then runs as it is).
    pub fn from_model(
        proto: &pb::ModelProto,
        config: &DetectorConfig,
        isa: Kernels,
    ) -> Option<Self> {
        let [_, channels, rows, columns] = config.input_shape;
        let layers = pattern::find(proto, channels)?;
        let mut background: Vec<Vec<f32>> = Vec::new();
        for layer in &layers {
            let mut acc = layer.bias.clone();
            if let Some(input) = background.last() {
                for tap in 0..9 {
                    accumulate_portable(
                        layer.tap(tap),
                        input.iter().copied().enumerate(),
                        &mut acc,
                    );
                }
            }
            relu_in_place(&mut acc);
            background.push(acc);
        }
        Some(SparseStem {
            isa,
            activity: Activity::new(rows, columns, layers.len()),
            previous: vec![Vec::new(); layers.len()],
            layers,
            rows,
            columns,
            background,
            hidden: Vec::new(),
            slots: Vec::new(),
            occupied: Vec::new(),
            values: Vec::new(),
            scratch: Vec::new(),
        })
    }

    /// Allocates the per-cell buffers (up to 4 B per cell and channel of the first
    /// layer): separate from [`Self::from_model`] so that a graph tract refuses is
    /// refused before a large grid's buffers are touched, and fallible so that a grid
    /// beyond memory is an error, not an abort.
    pub fn allocate(&mut self) -> Result<(), std::collections::TryReserveError> {
        let cells = self.rows * self.columns;
        let hidden_len = if self.layers.len() == 2 {
            self.background[0].len().saturating_mul(cells)
        } else {
            0
        };
        self.hidden.try_reserve_exact(hidden_len)?;
        self.slots.try_reserve_exact(cells)?;
        self.activity.allocate()?;
        for _ in 0..cells.min(hidden_len) {
            self.hidden.extend_from_slice(&self.background[0]);
        }
        self.slots.resize(cells, 0);
        Ok(())
    }

    /// The tensor tract's plan starts at instead of the graph input.
    pub fn output_name(&self) -> &str {
        &self.layers[self.layers.len() - 1].output
    }

    /// The shape of that tensor.
    pub fn output_shape(&self) -> [usize; 4] {
        [
            1,
            self.layers[self.layers.len() - 1].out_channels,
            self.rows,
            self.columns,
        ]
    }

    /// How many graph layers this replaces.
    pub fn layers(&self) -> usize {
        self.layers.len()
    }

    /// Writes the stem's output for the voxelized `columns` into `out` (NCHW,
    /// [`Self::output_shape`]). `out` must be the buffer the previous call wrote, or `fresh`.
    pub fn run(&mut self, columns: &VoxelColumns, out: &mut [f32], fresh: bool) {
        self.gather(columns);
        self.compute(out, fresh);
    }

    /// As [`Self::run`], from a dense input tensor (NCHW, the graph's input shape): its
    /// cells with a non-zero channel are the occupied ones, whatever their values.
    pub fn run_dense(&mut self, bev: &[f32], out: &mut [f32], fresh: bool) {
        self.gather_dense(bev);
        self.compute(out, fresh);
    }

    /// The layers over the columns [`Self::gather`] (or [`Self::gather_dense`]) took.
    fn compute(&mut self, out: &mut [f32], fresh: bool) {
        let plane = self.rows * self.columns;
        let last = self.layers.len() - 1;
        // The writes below split `out` into planes and ranges: a wrong length would
        // leave cells unwritten rather than fail.
        assert_eq!(
            out.len(),
            self.layers[last].out_channels * plane,
            "sparse stem: output of {} floats for {:?}",
            out.len(),
            self.output_shape()
        );
        let occupied: Vec<u32> = self.occupied.iter().map(|o| o.0).collect();
        self.activity.compute(&occupied);
        let ranges = cell_ranges(plane);
        for k in 0..=last {
            self.compute_layer(k);
            let (active, width) = (&self.activity.active[k], self.layers[k].out_channels);
            let (background, previous, scratch) =
                (&self.background[k], &self.previous[k], &self.scratch);
            // Range by range of cells, in parallel: the cells the last frame computed back
            // to the background, then this frame's. (One thread over them was a large
            // share of the stem; a task per plane read every line of `scratch` once per
            // plane.)
            if k < last {
                let mut pieces: Vec<&mut [f32]> = Vec::with_capacity(ranges.len());
                let mut rest = &mut self.hidden[..];
                for range in &ranges {
                    let (piece, tail) = std::mem::take(&mut rest).split_at_mut(range.len() * width);
                    pieces.push(piece);
                    rest = tail;
                }
                pieces
                    .into_par_iter()
                    .zip(&ranges)
                    .for_each(|(piece, range)| {
                        let cells = RangeCells {
                            range,
                            previous,
                            active,
                            background,
                            scratch,
                            width,
                        };
                        cells.write(|at, values| {
                            piece[at * width..(at + 1) * width].copy_from_slice(values)
                        });
                    });
            } else {
                let mut pieces: Vec<Vec<&mut [f32]>> =
                    ranges.iter().map(|_| Vec::with_capacity(width)).collect();
                for plane_values in out.chunks_mut(plane) {
                    let mut rest = plane_values;
                    for (piece, range) in pieces.iter_mut().zip(&ranges) {
                        let (part, tail) = std::mem::take(&mut rest).split_at_mut(range.len());
                        piece.push(part);
                        rest = tail;
                    }
                }
                pieces
                    .into_par_iter()
                    .zip(&ranges)
                    .for_each(|(mut planes, range)| {
                        // A fresh buffer is all background already once filled: nothing to put back.
                        let previous: &[u32] = if fresh { &[] } else { previous };
                        if fresh {
                            for (plane_values, &b) in planes.iter_mut().zip(background) {
                                plane_values.fill(b);
                            }
                        }
                        let cells = RangeCells {
                            range,
                            previous,
                            active,
                            background,
                            scratch,
                            width,
                        };
                        cells.write(|at, values| {
                            for (plane_values, &v) in planes.iter_mut().zip(values) {
                                plane_values[at] = v;
                            }
                        });
                    });
            }
        }
        for (previous, active) in self.previous.iter_mut().zip(&self.activity.active) {
            previous.clone_from(active);
        }
        for &(cell, _, _) in &self.occupied {
            self.slots[cell as usize] = 0;
        }
    }

    /// The occupied columns and their non-zero channels, in increasing channel order as
    /// a dense column would give them.
    fn gather(&mut self, columns: &VoxelColumns) {
        self.occupied.clear();
        self.values.clear();
        let reflectance = columns.reflectance_channel() as u32;
        for column in columns.iter() {
            let start = self.values.len() as u32;
            self.values
                .extend(column.flag_channels().map(|c| (c as u32, 1.0)));
            let mean = column.mean_reflectance();
            if mean != 0.0 {
                self.values.push((reflectance, mean));
            }
            self.occupied
                .push((column.cell(), start, self.values.len() as u32));
            self.slots[column.cell() as usize] = self.occupied.len() as u32;
        }
    }

    /// The cells of a dense NCHW tensor holding any non-zero value, and those values.
    fn gather_dense(&mut self, bev: &[f32]) {
        self.occupied.clear();
        self.values.clear();
        let cells = self.rows * self.columns;
        let channels = self.layers[0].in_channels;
        assert_eq!(
            bev.len(),
            channels * cells,
            "sparse stem: a dense input of {} floats",
            bev.len()
        );
        for cell in 0..cells {
            let start = self.values.len() as u32;
            self.values.extend(
                (0..channels)
                    .map(|c| (c as u32, bev[c * cells + cell]))
                    .filter(|&(_, v)| v != 0.0),
            );
            if self.values.len() as u32 > start {
                self.occupied
                    .push((cell as u32, start, self.values.len() as u32));
                self.slots[cell] = self.occupied.len() as u32;
            }
        }
    }

    /// Layer `k` at its active cells, into `scratch` (one row of outputs per cell).
    fn compute_layer(&mut self, k: usize) {
        let layer = &self.layers[k];
        let active = &self.activity.active[k];
        let width = layer.out_channels;
        self.scratch.clear();
        self.scratch.resize(active.len() * width, 0.0);
        let hidden_width = if k > 0 {
            self.layers[k - 1].out_channels
        } else {
            0
        };
        let inputs = LayerInputs {
            layer,
            first: k == 0,
            rows: self.rows as isize,
            columns: self.columns as isize,
            slots: &self.slots,
            occupied: &self.occupied,
            values: &self.values,
            hidden: &self.hidden,
            hidden_width,
            zeros: vec![0.0; hidden_width],
        };
        let isa = self.isa;
        // The hidden layer's dense inputs: several cells at once, sharing each weight
        // row's loads, where the kernel path takes this width; otherwise a task of a few
        // cells, one by one (a dispatch each task, not each cell).
        let shared = if k > 0 {
            dispatch(isa, GroupCells(width))
        } else {
            0
        };
        let group = if shared > 1 { shared } else { CELLS_A_TASK };
        self.scratch
            .par_chunks_mut(width * group)
            .zip(active.par_chunks(group))
            .for_each(|(acc, cells)| {
                dispatch(
                    isa,
                    CellGroup {
                        inputs: &inputs,
                        cells,
                        acc,
                        shared,
                    },
                );
            });
    }
}

/// Cells a task of the first layer (or of a layer the grouped kernel does not take).
const CELLS_A_TASK: usize = 16;

/// How many cells of outputs `width` wide the path takes at once ([`group_cells`]).
struct GroupCells(usize);

impl WithSimd for GroupCells {
    type Output = usize;

    #[inline(always)]
    unsafe fn with_simd<S: Simd>(self) -> usize {
        group_cells::<S>(self.0)
    }
}

/// A group of active cells: of the hidden layer, as many as the path takes at once
/// (`shared`), computed together (bias, the nine taps' multiply-accumulates of every cell
/// at once, ReLU); otherwise, or for the last group if shorter, cell by cell.
struct CellGroup<'a> {
    inputs: &'a LayerInputs<'a>,
    cells: &'a [u32],
    acc: &'a mut [f32],
    shared: usize,
}

impl WithSimd for CellGroup<'_> {
    type Output = ();

    #[inline(always)]
    unsafe fn with_simd<S: Simd>(self) {
        let CellGroup {
            inputs,
            cells,
            acc,
            shared,
        } = self;
        let layer = inputs.layer;
        let width = layer.out_channels;
        if inputs.first || shared < 2 || cells.len() != shared {
            for (acc, &cell) in acc.chunks_mut(width).zip(cells) {
                Cell { inputs, cell, acc }.with_simd::<S>();
            }
            return;
        }
        for row in acc.chunks_mut(width) {
            row.copy_from_slice(&layer.bias);
        }
        let (rows, columns) = (inputs.rows, inputs.columns);
        let w = inputs.hidden_width;
        let zeros = inputs.zeros.as_ptr();
        let mut neighbours = [zeros; 8];
        for tap in 0..9 {
            let (ky, kx) = ((tap / 3) as isize, (tap % 3) as isize);
            for (pointer, &cell) in neighbours.iter_mut().zip(cells) {
                let (ny, nx) = (
                    cell as isize / columns + ky - 1,
                    cell as isize % columns + kx - 1,
                );
                *pointer = if (0..rows).contains(&ny) && (0..columns).contains(&nx) {
                    inputs.hidden[(ny * columns + nx) as usize * w..].as_ptr()
                } else {
                    zeros
                };
            }
            // SAFETY: `dispatch` runs this for `S`; every pointer has `w` floats (a hidden
            // row, or the zero row of `w`).
            let taken = unsafe {
                accumulate_cells::<S>(layer.tap(tap), &neighbours[..cells.len()], w, acc)
            };
            assert!(
                taken,
                "sparse stem: a group of {} cells of width {w} refused",
                cells.len()
            );
        }
        relu_in_place(acc);
    }
}

/// What a layer reads at a cell's neighbours.
struct LayerInputs<'a> {
    layer: &'a StemLayer,
    /// The first layer reads the occupied columns' values, the second the hidden layer.
    first: bool,
    rows: isize,
    columns: isize,
    slots: &'a [u32],
    occupied: &'a [(u32, u32, u32)],
    values: &'a [(u32, f32)],
    hidden: &'a [f32],
    hidden_width: usize,
    /// `hidden_width` zeros: a neighbour outside the grid.
    zeros: Vec<f32>,
}

/// One active cell of a layer: bias, the nine taps' multiply-accumulates, ReLU, into `acc`.
struct Cell<'a> {
    inputs: &'a LayerInputs<'a>,
    cell: u32,
    acc: &'a mut [f32],
}

impl WithSimd for Cell<'_> {
    type Output = ();

    #[inline(always)]
    unsafe fn with_simd<S: Simd>(self) {
        let Cell { inputs, cell, acc } = self;
        let layer = inputs.layer;
        acc.copy_from_slice(&layer.bias);
        let (rows, columns) = (inputs.rows, inputs.columns);
        let (y, x) = (cell as isize / columns, cell as isize % columns);
        for ky in 0..3isize {
            let ny = y + ky - 1;
            if !(0..rows).contains(&ny) {
                continue;
            }
            for kx in 0..3isize {
                let nx = x + kx - 1;
                if !(0..columns).contains(&nx) {
                    continue;
                }
                let (n, tap) = ((ny * columns + nx) as usize, (ky * 3 + kx) as usize);
                let block = layer.tap(tap);
                // SAFETY: `dispatch` runs this for `S`.
                unsafe {
                    if inputs.first {
                        let slot = inputs.slots[n];
                        if slot != 0 {
                            let (_, start, end) = inputs.occupied[slot as usize - 1];
                            let column = inputs.values[start as usize..end as usize]
                                .iter()
                                .map(|&(c, v)| (c as usize, v));
                            accumulate::<S>(block, column, acc);
                        }
                    } else {
                        let w = inputs.hidden_width;
                        let input = &inputs.hidden[n * w..(n + 1) * w];
                        accumulate::<S>(block, input.iter().copied().enumerate(), acc);
                    }
                }
            }
        }
        relu_in_place(acc);
    }
}
