//! Gauss-Kronrod quadrature for the integrals with no closed form the planner needs (the
//! exposure of an entry turn); the oracle's adaptive integrator uses the same rule.

/// Gauss-Kronrod 7/15 abscissae on [-1, 1] (QUADPACK qk15), non-negative half.
const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
/// Kronrod weights for `XGK`.
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_2,
    0.140_653_259_715_525_9,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_8,
];
/// Gauss weights for the odd-indexed `XGK` (the 7-point rule).
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// One Gauss-Kronrod panel of `f` on [a, b]: (Kronrod estimate, |Kronrod - Gauss|).
pub fn gk15(f: &dyn Fn(f64) -> f64, a: f64, b: f64) -> (f64, f64) {
    let (mut k, mut g) = (0.0, 0.0);
    for (x, wk, wg) in gk15_nodes(a, b) {
        let fx = f(x);
        k += wk * fx;
        g += wg * fx;
    }
    (k, (k - g).abs())
}

/// The GK15 rule on [a, b] as 15 `(x, Kronrod weight, Gauss weight)` triples (Gauss weight 0
/// at the Kronrod-only nodes), scaled to the interval: for integrands that share their nodes
/// (one arc against many threats), `sum w_k f(x)` is the estimate and `|sum (w_k - w_g) f(x)|`
/// its error, as [`gk15`] computes them.
pub fn gk15_nodes(a: f64, b: f64) -> [(f64, f64, f64); 15] {
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let mut out = [(c, WGK[7] * h, WG[3] * h); 15];
    for i in 0..7 {
        let dx = h * XGK[i];
        let wg = if i % 2 == 1 { WG[i / 2] * h } else { 0.0 };
        out[2 * i] = (c - dx, WGK[i] * h, wg);
        out[2 * i + 1] = (c + dx, WGK[i] * h, wg);
    }
    out
}

/// Integral of `f` over [a, b] by recursive bisection of GK15 panels until each panel's error
/// estimate is below `abs_tol` or near its value's rounding (at most `depth` halvings). The
/// tolerance is per panel, not shared out: a spike at an end is refined by about two panels
/// per halving, so the total error stays a small multiple of `abs_tol`, and no panel is asked
/// for more digits than a double has.
pub fn integrate_recursive(
    f: &dyn Fn(f64) -> f64,
    a: f64,
    b: f64,
    abs_tol: f64,
    depth: u32,
) -> f64 {
    let (v, e) = gk15(f, a, b);
    if e <= abs_tol || e <= 1e-14 * v.abs() || depth == 0 || !v.is_finite() {
        return v;
    }
    let m = 0.5 * (a + b);
    if m <= a || m >= b {
        return v;
    }
    integrate_recursive(f, a, m, abs_tol, depth - 1)
        + integrate_recursive(f, m, b, abs_tol, depth - 1)
}
