//! What a curvature run is asked for, as its caller gives it ([`Params`]: radii, estimators,
//! grid resolution, integrator), checked before any work ([`Params::validate`]) and resolved
//! against the mesh into a [`JobConfig`] with radii in world units ([`Params::resolve`]).

use super::JobConfig;
use crate::estimate::Estimator;
use crate::integrate::Integrator;

/// A kernel radius: world units, or a fraction of the mesh's bounding-box diagonal.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Radius {
    /// World units.
    World(f64),
    /// A fraction of the bounding-box diagonal of the mesh's referenced vertices (0.01 = 1%).
    Diag(f64),
}

impl Radius {
    /// The radius in world units for a mesh whose bounding-box diagonal is `diag`.
    pub fn world(self, diag: f64) -> f64 {
        match self {
            Radius::World(v) => v,
            Radius::Diag(f) => f * diag,
        }
    }
}

impl std::fmt::Display for Radius {
    /// As users type it: `0.1`, or `2%` for a fraction of the diagonal.
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Radius::World(v) => write!(f, "{v}"),
            // Up to 12 significant digits, so that 0.07 shows as 7%, not 7.000000000000001%.
            Radius::Diag(x) => {
                let pct = format!("{:.12e}", x * 100.0).parse::<f64>().unwrap_or(x * 100.0);
                write!(f, "{pct}%")
            }
        }
    }
}

impl std::str::FromStr for Radius {
    type Err = String;
    /// Parses `0.25` (world units) or `2%` (of the bounding-box diagonal).
    fn from_str(s: &str) -> Result<Radius, String> {
        let (num, pct) = match s.trim().strip_suffix('%') {
            Some(n) => (n, true),
            None => (s, false),
        };
        let v: f64 = num.trim().parse().map_err(|_| format!("'{s}' is not a radius (a number, or a percentage such as 2%)"))?;
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("radius '{s}' must be positive"));
        }
        Ok(if pct { Radius::Diag(v / 100.0) } else { Radius::World(v) })
    }
}

/// Why parameters were refused. Each says which parameter and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A parameter is out of its range.
    #[error("{0}")]
    Invalid(String),
}

fn invalid<T>(msg: String) -> Result<T, ParamError> {
    Err(ParamError::Invalid(msg))
}

/// The parameters that change results.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Params {
    /// Kernel radii (the scales), in the order of the output's scales.
    pub radii: Vec<Radius>,
    /// Estimators, each at every radius, in the order of the output's slots.
    pub estimators: Vec<Estimator>,
    /// Grid steps per radius: h = r / voxels_per_radius.
    pub voxels_per_radius: f64,
    /// The moment integrator.
    pub integrator: Integrator,
    /// Also choose the radius per vertex among `radii` ([`crate::auto`]): `--radius auto`.
    #[serde(default)]
    pub auto: bool,
    /// The scanner's viewpoint (world units), which decides the side of a surface that is not
    /// closed as a range map's `camera` element does, and in its place: `--viewpoint`.
    #[serde(default)]
    pub viewpoint: Option<[f64; 3]>,
}

/// The ladder `--radius auto` stands for: 1% to 16% of the bounding-box diagonal.
pub const AUTO_RANGE: (Radius, Radius) = (Radius::Diag(0.01), Radius::Diag(0.16));

/// The radii of a range `a..b` (both world units or both shares of the diagonal): a geometric
/// ladder from a to b whose steps are at most √2.
pub fn ladder(a: Radius, b: Radius) -> Result<Vec<Radius>, String> {
    let (x, y, make): (f64, f64, fn(f64) -> Radius) = match (a, b) {
        (Radius::World(x), Radius::World(y)) => (x, y, Radius::World),
        (Radius::Diag(x), Radius::Diag(y)) => (x, y, Radius::Diag),
        _ => return Err(format!("radius range {a}..{b}: give both ends in the same unit (both % or both model units)")),
    };
    if !(x.is_finite() && y.is_finite()) || y <= x {
        return Err(format!("radius range {a}..{b}: the end must be larger than the start"));
    }
    let steps = ((y / x).ln() / std::f64::consts::SQRT_2.ln() - 1e-9).ceil().max(1.0) as usize;
    Ok((0..=steps).map(|i| make(x * (y / x).powf(i as f64 / steps as f64))).collect())
}

/// Default grid resolution, chosen from the accuracy/speed table (`docs/benchmarks.md`): at
/// r/h = 16 the columns integrator is within 1% RMS on the test shapes (0.2–0.9%) at about twice
/// the speed of r/h = 32 (0.1–0.6%) and 0.6× that of r/h = 8 (0.6–2.7%).
pub const DEFAULT_VOXELS_PER_RADIUS: f64 = 16.0;

/// Allowed grid steps per radius.
pub const VOXELS_PER_RADIUS: std::ops::RangeInclusive<f64> = 2.0..=256.0;

/// Most grid steps per radius for the fft integrator: its bricks are at most 192³ voxels, and
/// a brick's core must stay wider than its two halos of r + 3.
pub const FFT_MAX_VOXELS_PER_RADIUS: f64 = 64.0;

/// Most grid steps per axis over the mesh's bounding box (21-bit Morton keys, i64 tiles).
pub const MAX_GRID_STEPS: f64 = 1.0e6;

impl Params {
    /// The scanner's viewpoint: `--viewpoint`'s, else the input's `camera` element's
    /// (`camera`), with whether `--viewpoint` gave it.
    pub fn viewpoint_over(&self, camera: Option<[f64; 3]>) -> Option<([f64; 3], bool)> {
        self.viewpoint.map(|v| (v, true)).or(camera.map(|v| (v, false)))
    }

    /// The `ball` estimator at `radii`, r/h = 16, columns integrator.
    pub fn new(radii: &[Radius]) -> Params {
        Params {
            radii: radii.to_vec(),
            estimators: vec![Estimator::Ball],
            voxels_per_radius: DEFAULT_VOXELS_PER_RADIUS,
            integrator: Integrator::Columns,
            auto: false,
            viewpoint: None,
        }
    }

    /// Checks everything that does not need the mesh, before any work: at least one radius,
    /// each positive; estimators given once each; r/h within [`VOXELS_PER_RADIUS`]; estimators
    /// that read the column occupancy only with the columns integrator.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.radii.is_empty() {
            return invalid("at least one radius is needed".into());
        }
        if let Some(v) = self.viewpoint.filter(|v| !v.iter().all(|x| x.is_finite())) {
            return invalid(format!("the viewpoint ({}, {}, {}) must be finite", v[0], v[1], v[2]));
        }
        if let Some(r) = self.radii.iter().find(|r| !matches!(r, Radius::World(v) | Radius::Diag(v) if v.is_finite() && *v > 0.0)) {
            return invalid(format!("radius {r} must be positive and finite"));
        }
        if self.estimators.is_empty() {
            return invalid("at least one estimator is needed".into());
        }
        if let Some((i, e)) = self.estimators.iter().enumerate().find(|(i, e)| self.estimators[..*i].contains(e)) {
            return invalid(format!("estimator {e} is given twice (position {} of --estimator)", i + 1));
        }
        if !(self.voxels_per_radius.is_finite() && VOXELS_PER_RADIUS.contains(&self.voxels_per_radius)) {
            return invalid(format!(
                "--voxels-per-radius must be between {} and {}, got {}",
                VOXELS_PER_RADIUS.start(),
                VOXELS_PER_RADIUS.end(),
                self.voxels_per_radius
            ));
        }
        if self.integrator == Integrator::Fft && self.voxels_per_radius > FFT_MAX_VOXELS_PER_RADIUS {
            return invalid(format!(
                "--integrator fft supports --voxels-per-radius up to {FFT_MAX_VOXELS_PER_RADIUS} (its FFT bricks are at most 192³), got {}; use --integrator columns",
                self.voxels_per_radius
            ));
        }
        if self.auto {
            if self.radii.len() < 2 {
                return invalid("--radius auto chooses among at least two radii".into());
            }
            if !self.estimators.iter().any(|e| e.imp().fifth_field().name == "offset") {
                return invalid(
                    "--radius auto reads the noise from the vertices' offsets: add --estimator ball-surface (or normal-field, ball-robust)"
                        .into(),
                );
            }
        }
        if self.integrator != Integrator::Columns {
            let bad: Vec<&str> =
                self.estimators.iter().filter(|e| e.imp().requests().iter().any(|q| q.needs_columns())).map(|e| e.cli_name()).collect();
            if !bad.is_empty() {
                return invalid(format!(
                    "--estimator {} need --integrator columns (they integrate on the column occupancy)",
                    bad.join(" and ")
                ));
            }
        }
        Ok(())
    }

    /// The job configuration for a mesh whose bounding-box diagonal is `diag` (world units):
    /// radii in world units, checked against the grid size, with tile width `tile_cols`.
    pub fn resolve(&self, diag: f64, tile_cols: i64) -> Result<JobConfig, ParamError> {
        self.validate()?;
        if !(diag.is_finite() && diag > 0.0) {
            return invalid(format!("the mesh spans no volume (bounding-box diagonal {diag})"));
        }
        let radii_world: Vec<f64> = self.radii.iter().map(|r| r.world(diag)).collect();
        for (r, &w) in self.radii.iter().zip(&radii_world) {
            if !(w.is_finite() && w > 0.0) {
                return invalid(format!("radius {r} is {w} in world units for this mesh (diagonal {diag})"));
            }
            if diag / (w / self.voxels_per_radius) > MAX_GRID_STEPS {
                return invalid(format!(
                    "radius {w} is too small for this mesh (diagonal {diag}): the grid would exceed 10⁶ steps per axis"
                ));
            }
        }
        Ok(JobConfig {
            radii_world,
            voxels_per_radius: self.voxels_per_radius,
            integrator: self.integrator,
            tile_cols,
            estimators: self.estimators.clone(),
            max_batch: 0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radius_parsing() {
        assert_eq!("2%".parse(), Ok(Radius::Diag(0.02)));
        assert_eq!("0.25".parse(), Ok(Radius::World(0.25)));
        assert!("-1".parse::<Radius>().is_err() && "abc".parse::<Radius>().is_err() && "0%".parse::<Radius>().is_err());
        assert_eq!("7%".parse::<Radius>().unwrap().to_string(), "7%");
        assert_eq!(Radius::World(0.1).to_string(), "0.1");
    }

    #[test]
    fn ladders_are_geometric_and_end_at_the_ends() {
        let l = ladder(Radius::Diag(0.01), Radius::Diag(0.16)).unwrap();
        assert_eq!(l.len(), 9);
        for (i, r) in l.iter().enumerate() {
            let Radius::Diag(x) = r else { panic!("{r}") };
            assert!((x / (0.01 * 2f64.powf(i as f64 / 2.0)) - 1.0).abs() < 1e-12, "{i}: {x}");
        }
        // A span that is no power of √2: equal steps below √2, both ends kept.
        let l = ladder(Radius::World(1.0), Radius::World(3.0)).unwrap();
        assert_eq!((l.len(), l[0], l[l.len() - 1]), (5, Radius::World(1.0), Radius::World(3.0)));
        assert!(ladder(Radius::World(1.0), Radius::Diag(0.1)).unwrap_err().contains("same unit"));
        assert!(ladder(Radius::World(2.0), Radius::World(1.0)).unwrap_err().contains("larger"));
        let mut p = Params { auto: true, ..Params::new(&l) };
        assert!(p.validate().unwrap_err().to_string().contains("ball-surface"));
        p.estimators = vec![Estimator::BallSurface];
        assert_eq!(p.validate(), Ok(()));
    }

    #[test]
    fn validation_names_the_parameter() {
        let mut p = Params::new(&[Radius::World(0.1)]);
        assert_eq!(p.validate(), Ok(()));
        p.voxels_per_radius = 1.0;
        assert!(p.validate().unwrap_err().to_string().contains("--voxels-per-radius"));
        p.voxels_per_radius = 16.0;
        p.estimators = vec![Estimator::Ball, Estimator::Patch, Estimator::Ball];
        assert!(p.validate().unwrap_err().to_string().contains("ball is given twice"));
        p.estimators = vec![Estimator::Sphere];
        p.integrator = Integrator::Fft;
        assert!(p.validate().unwrap_err().to_string().contains("need --integrator columns"));
        p.integrator = Integrator::Columns;
        assert!(p.resolve(0.0, 192).unwrap_err().to_string().contains("spans no volume"));
        assert!(p.resolve(1e9, 192).unwrap_err().to_string().contains("too small"));
        assert_eq!(p.resolve(2.0, 64).unwrap().radii_world, vec![0.1]);
    }
}
