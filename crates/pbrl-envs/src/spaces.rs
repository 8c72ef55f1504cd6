//! Observation and action spaces with Gymnasium's semantics: `Box` (bounds, shape, dtype) and
//! `Discrete` (n values from `start`), `contains`, and sampling from a caller's seeded RNG.

use rand::{Rng, RngExt};
use rand_distr::{Distribution, Exp1, StandardNormal};
use serde::Serialize;
use std::fmt;

/// Element type of a `Box` space, as Gymnasium reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DType {
    Float32,
    Float64,
}

impl DType {
    /// Rounds `x` to this dtype (values are carried as `f64` everywhere; a `Float32` space's
    /// values are exactly representable in `f32`).
    pub fn round(self, x: f64) -> f64 {
        match self {
            DType::Float32 => x as f32 as f64,
            DType::Float64 => x,
        }
    }
}

impl fmt::Display for DType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DType::Float32 => "float32",
            DType::Float64 => "float64",
        })
    }
}

/// `gymnasium.spaces.Box` restricted to one dimension (every task here has flat observations).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoxSpace {
    pub low: Vec<f64>,
    pub high: Vec<f64>,
    pub dtype: DType,
}

/// `gymnasium.spaces.Discrete(n, start)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct DiscreteSpace {
    pub n: usize,
    pub start: i64,
}

/// A space: what an environment accepts as actions or returns as observations.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "type")]
pub enum Space {
    Box(BoxSpace),
    Discrete(DiscreteSpace),
}

/// One action, in the form of the environment's action space; in JSON an integer or an array
/// of numbers (as a recorded segment's actions are written, `pbrl pairs`).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(untagged)]
pub enum Action {
    Discrete(i64),
    Continuous(Vec<f64>),
}

impl BoxSpace {
    pub fn new(low: Vec<f64>, high: Vec<f64>, dtype: DType) -> Self {
        assert_eq!(low.len(), high.len(), "Box bounds must have one shape");
        let low = low.into_iter().map(|x| dtype.round(x)).collect();
        let high = high.into_iter().map(|x| dtype.round(x)).collect();
        BoxSpace { low, high, dtype }
    }

    /// A box with the same bounds in every dimension.
    pub fn uniform(low: f64, high: f64, dim: usize, dtype: DType) -> Self {
        Self::new(vec![low; dim], vec![high; dim], dtype)
    }

    pub fn dim(&self) -> usize {
        self.low.len()
    }

    pub fn shape(&self) -> Vec<usize> {
        vec![self.dim()]
    }

    /// `Box.contains`: right length, representable in the dtype, finite bounds respected.
    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.dim()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(&v, (&lo, &hi))| self.dtype.round(v) == v && v >= lo && v <= hi)
    }

    /// `Box.sample`: uniform on bounded dimensions, normal on unbounded ones, shifted exponential
    /// on half-bounded ones; Gymnasium's scheme, drawn from `rng`.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        self.low
            .iter()
            .zip(&self.high)
            .map(|(&lo, &hi)| {
                let v = match (lo.is_finite(), hi.is_finite()) {
                    (true, true) => lo + (hi - lo) * rng.random::<f64>(),
                    (false, false) => StandardNormal.sample(rng),
                    (true, false) => lo + Distribution::<f64>::sample(&Exp1, rng),
                    (false, true) => hi - Distribution::<f64>::sample(&Exp1, rng),
                };
                // Rounding to float32 may step just past a bound; clamp as Gymnasium's clip does.
                self.dtype.round(v).clamp(lo, hi)
            })
            .collect()
    }
}

impl DiscreteSpace {
    pub fn new(n: usize) -> Self {
        DiscreteSpace { n, start: 0 }
    }

    pub fn contains(&self, a: i64) -> bool {
        a >= self.start && a - self.start < self.n as i64
    }

    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> i64 {
        self.start + rng.random_range(0..self.n) as i64
    }
}

impl Space {
    pub fn contains(&self, a: &Action) -> bool {
        match (self, a) {
            (Space::Box(b), Action::Continuous(x)) => b.contains(x),
            (Space::Discrete(d), Action::Discrete(i)) => d.contains(*i),
            _ => false,
        }
    }

    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Action {
        match self {
            Space::Box(b) => Action::Continuous(b.sample(rng)),
            Space::Discrete(d) => Action::Discrete(d.sample(rng)),
        }
    }

    /// Number of scalars in one element: the box dimension, or 1 for a discrete value.
    pub fn flat_dim(&self) -> usize {
        match self {
            Space::Box(b) => b.dim(),
            Space::Discrete(_) => 1,
        }
    }
}

impl fmt::Display for Space {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Space::Discrete(d) if d.start == 0 => write!(f, "Discrete({})", d.n),
            Space::Discrete(d) => write!(f, "Discrete({}, start={})", d.n, d.start),
            Space::Box(b) => {
                // Gymnasium's repr: scalars for uniform bounds, else NumPy-style vectors, with
                // values printed at the space's precision.
                let num = |x: f64| match b.dtype {
                    DType::Float32 => (x as f32).to_string(),
                    DType::Float64 => x.to_string(),
                };
                let bounds = |v: &[f64]| {
                    if v.iter().all(|&x| x == v[0]) {
                        num(v[0])
                    } else {
                        let s: Vec<String> = v.iter().map(|&x| num(x)).collect();
                        format!("[{}]", s.join(" "))
                    }
                };
                if b.dim() == 0 {
                    return write!(f, "Box((0,), {})", b.dtype);
                }
                write!(
                    f,
                    "Box({}, {}, ({},), {})",
                    bounds(&b.low),
                    bounds(&b.high),
                    b.dim(),
                    b.dtype
                )
            }
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Action::Discrete(i) => write!(f, "{i}"),
            Action::Continuous(v) => {
                let s: Vec<String> = v.iter().map(|x| x.to_string()).collect();
                write!(f, "[{}]", s.join(", "))
            }
        }
    }
}
