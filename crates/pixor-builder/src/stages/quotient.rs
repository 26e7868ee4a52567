//! `float32(float64(s / c))` for finite float64 sums `s` and positive integer counts
//! `c` up to 2^24, exactly wherever the result is a normal float32 below its largest
//! (a subnormal or overflowing mean is rounded as the runtime's division rounds it), in
//! runtimes whose division is not exact: tract rewrites every float division as a
//! multiplication by the reciprocal, which moves a quotient near a float32 rounding
//! midpoint to the wrong side of it.
//!
//! The approximate quotient, rounded to float32 (`f`), is at most one float32 step from
//! the exact result. Its neighbours are `f · (1 ± 2^-23.5)` rounded to float32 (the
//! factor is between 0.7 and 1.5 steps for every normal `f`), and the midpoints between
//! `f` and each neighbour are exact in float64. Where `float64(s / c)` lies against a
//! midpoint `m` is decided without dividing: `e = s - m·c` is exact (`m` has 25
//! significant bits, `c` far fewer, and Sterbenz's lemma holds as `m·c` is within a
//! factor two of `s`), and `float64(s / c) = m` iff `|e| <= c·u/2`, with `u` the float64
//! step at `m` (`m` is even in float64, so it wins ties). At a midpoint the even float32
//! of the two wins, as a float32 rounding of `m` does. Costs some thirty element-wise
//! operations per cell, in float64.

use tract_onnx::pb::tensor_proto::DataType;

use super::nodes::StageWriter;

/// float64 `a op b`.
fn op2(w: &mut StageWriter, op: &str, a: &str, b: &str) -> String {
    w.op(op, &[a, b], vec![])
}

fn f64_scalar(w: &mut StageWriter, what: &str, v: f64) -> String {
    w.f64s(what, &[], &[v])
}

/// The float32 `g` as float64.
fn widen(w: &mut StageWriter, g: &str) -> String {
    w.cast(g, DataType::Double)
}

/// Whether the float32 values `a` (float64 here) are even multiples of the step `step`.
fn is_even(w: &mut StageWriter, a: &str, step: &str) -> String {
    let n = op2(w, "Div", a, step);
    let two = f64_scalar(w, "two", 2.0);
    let half = op2(w, "Div", &n, &two);
    let whole = w.op("Floor", &[&half], vec![]);
    op2(w, "Equal", &half, &whole)
}

/// How `float64(s / c)` compares with the midpoint `m` whose float64 step is `u`:
/// (above, at).
fn against(w: &mut StageWriter, s: &str, c: &str, m: &str, u: &str) -> (String, String) {
    let mc = op2(w, "Mul", m, c);
    let e = op2(w, "Sub", s, &mc);
    let e_abs = w.op("Abs", &[&e], vec![]);
    let half = f64_scalar(w, "half", 0.5);
    let reach = op2(w, "Mul", c, u);
    let reach = op2(w, "Mul", &reach, &half);
    let at = op2(w, "LessOrEqual", &e_abs, &reach);
    let zero = f64_scalar(w, "zero", 0.0);
    let positive = op2(w, "Greater", &e, &zero);
    let not_at = w.op("Not", &[&at], vec![]);
    let above = op2(w, "And", &positive, &not_at);
    (above, at)
}

/// The float32 tensor `float32(float64(sums / counts))`; `counts` are float64 integers
/// from 1 to 2^24, `sums` finite float64.
pub(crate) fn exact_quotient(w: &mut StageWriter, signed_sums: &str, counts: &str) -> String {
    // Rounding to nearest is symmetric: work on |s|, give the sign back at the end.
    let sums = &w.op("Abs", &[signed_sums], vec![]);
    let approximate = op2(w, "Div", sums, counts);
    let f = w.cast(&approximate, DataType::Float);
    let f64_ = widen(w, &f);
    let up = f64_scalar(w, "step_up", 1.0 + 2f64.powf(-23.5));
    let down = f64_scalar(w, "step_down", 1.0 - 2f64.powf(-23.5));
    let next = op2(w, "Mul", &f64_, &up);
    let next = w.cast(&next, DataType::Float);
    let next = widen(w, &next);
    let prev = op2(w, "Mul", &f64_, &down);
    let prev = w.cast(&prev, DataType::Float);
    let prev = widen(w, &prev);
    let half = f64_scalar(w, "half", 0.5);
    let mid_hi = op2(w, "Add", &f64_, &next);
    let mid_hi = op2(w, "Mul", &mid_hi, &half);
    let mid_lo = op2(w, "Add", &prev, &f64_);
    let mid_lo = op2(w, "Mul", &mid_lo, &half);
    let step_hi = op2(w, "Sub", &next, &f64_);
    let step_lo = op2(w, "Sub", &f64_, &prev);
    let to_f64_step = f64_scalar(w, "float64_step", 2f64.powi(-29));
    let u_hi = op2(w, "Mul", &step_hi, &to_f64_step);
    let u_lo = op2(w, "Mul", &step_lo, &to_f64_step);
    let (above_hi, at_hi) = against(w, sums, counts, &mid_hi, &u_hi);
    let (above_lo, at_lo) = against(w, sums, counts, &mid_lo, &u_lo);
    let below_lo = {
        let either = op2(w, "Or", &above_lo, &at_lo);
        w.op("Not", &[&either], vec![])
    };
    let f_even_hi = is_even(w, &f64_, &step_hi);
    let f_even_lo = is_even(w, &f64_, &step_lo);
    let tie_hi = w.op("Where", &[&f_even_hi, &f64_, &next], vec![]);
    let tie_lo = w.op("Where", &[&f_even_lo, &f64_, &prev], vec![]);
    let r = w.op("Where", &[&at_lo, &tie_lo, &f64_], vec![]);
    let r = w.op("Where", &[&below_lo, &prev, &r], vec![]);
    let r = w.op("Where", &[&at_hi, &tie_hi, &r], vec![]);
    let r = w.op("Where", &[&above_hi, &next, &r], vec![]);
    // A zero quotient is exact already (its neighbours are not normal numbers).
    let zero = f64_scalar(w, "zero", 0.0);
    let is_zero = op2(w, "Equal", &f64_, &zero);
    let r = w.op("Where", &[&is_zero, &f64_, &r], vec![]);
    let negative = op2(w, "Less", signed_sums, &zero);
    let flipped = w.op("Neg", &[&r], vec![]);
    let r = w.op("Where", &[&negative, &flipped, &r], vec![]);
    w.cast(&r, DataType::Float)
}
