//! What viewers read: the standard vertex properties `nx ny nz` (unit normals), `quality` (one
//! scalar) and `red green blue` (a diverging colour map of one field, symmetric about 0), taken
//! from the named output fields so that MeshLab, CloudCompare, Open3D, trimesh and Blender show
//! curvature without knowing our names.
//!
//! A field is chosen by its output name (`ball_H_r1`) or by a short name (`H`, `k1`, `feature`),
//! which means that field of the first estimator at the first scale. The colour range is ±the
//! 98th percentile of |field| (over up to 2²⁰ vertices taken at a fixed stride), so that a few
//! extreme vertices do not wash the map out. Vertices with no value, or whose ball is flagged
//! (its `cover` below [`crate::store::schema::COVERED`]), are coloured [`NEUTRAL`]; the quality is the
//! field's value (NaN where it has none), the normal 0 0 0 where there is none.

use crate::store::VertexValues;
use crate::store::schema::COVERED;

/// The colour of a vertex with no value or a flagged one: a mid grey, darker than the map's
/// centre (0 is a light grey).
pub const NEUTRAL: [u8; 3] = [128, 128, 128];

/// Which field a standard property shows: the output's default (H, or `feature` for
/// features), none, or a named field (`none` on the command line is [`Pick::Off`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Pick {
    /// The output's default field.
    #[default]
    Default,
    /// No such property.
    Off,
    /// A field by name ([`column()`]).
    Field(String),
}

impl std::str::FromStr for Pick {
    type Err = std::convert::Infallible;
    fn from_str(s: &str) -> Result<Pick, Self::Err> {
        Ok(if s == "none" { Pick::Off } else { Pick::Field(s.to_owned()) })
    }
}

impl Pick {
    /// The field's name, `default` for [`Pick::Default`].
    pub fn name<'a>(&'a self, default: &'a str) -> Option<&'a str> {
        match self {
            Pick::Default => Some(default),
            Pick::Off => None,
            Pick::Field(f) => Some(f),
        }
    }
}

/// Where the standard properties come from in a row of named values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct View {
    /// Column of nx (ny and nz follow).
    pub normal: Option<usize>,
    /// Column of the quality field.
    pub quality: Option<usize>,
    /// Column of the colour field, its range (|value| mapped to the map's ends) and the column
    /// of its ball's `cover`, when it has one.
    pub color: Option<Colour>,
}

/// The colour field of a [`View`].
#[derive(Clone, Debug, PartialEq)]
pub struct Colour {
    /// Column of the field.
    pub column: usize,
    /// The value mapped to the map's ends (and its negative).
    pub range: f32,
    /// Column of the `cover` of the same estimator and scale, if any.
    pub cover: Option<usize>,
    /// The field's output name (for the header comment).
    pub name: String,
}

/// A field name that matches no output column.
#[derive(Debug, thiserror::Error)]
#[error("--{flag} {name}: no such output field; give one of {}, or a short name such as {}", .names.join(", "), .short)]
pub struct NoField {
    flag: &'static str,
    name: String,
    names: Vec<String>,
    short: String,
}

/// The column of field `name` among `names`: an exact output name, or a short one (`H`: the
/// first `<estimator>_H_r0`; `feature`: `feature_r0`).
pub fn column(names: &[String], name: &str) -> Option<usize> {
    names.iter().position(|n| n == name).or_else(|| {
        names.iter().position(|n| {
            n.strip_suffix("_r0").is_some_and(|stem| {
                stem == name || stem.strip_suffix(name).is_some_and(|p| p.ends_with('_') && !p[..p.len() - 1].contains('_'))
            })
        })
    })
}

/// The column of field `name` among `names` ([`column()`]), or an error for `--flag` naming
/// the fields there are.
pub fn find(names: &[String], flag: &'static str, name: &str) -> Result<usize, NoField> {
    column(names, name).ok_or_else(|| NoField { flag, name: name.to_owned(), names: names.to_vec(), short: short_names(names).join(", ") })
}

impl View {
    /// No standard properties (a plain mesh).
    pub const NONE: View = View { normal: None, quality: None, color: None };

    /// The view of `vals` over `n` vertices: normals from the first `*_nx_r0` column, quality
    /// and colour from the fields named (`None`: none), the colour range measured on the values.
    pub fn new(vals: &dyn VertexValues, n: usize, quality: Option<&str>, color: Option<&str>) -> Result<View, NoField> {
        let names = vals.names();
        let find = |flag, f: Option<&str>| f.map(|f| find(names, flag, f)).transpose();
        let quality = find("quality", quality)?;
        let color = find("color", color)?.map(|c| {
            let name = names[c].clone();
            let cover = cover_of(&name).and_then(|cv| names.iter().position(|n| *n == cv));
            Colour { column: c, range: range(vals, n, c), cover, name }
        });
        let normal = names.iter().position(|n| n.ends_with("_nx_r0")).filter(|&i| {
            names.get(i + 1).is_some_and(|n| n.ends_with("_ny_r0")) && names.get(i + 2).is_some_and(|n| n.ends_with("_nz_r0"))
        });
        Ok(View { normal, quality, color })
    }

    /// Header comments saying what the standard properties hold.
    pub fn comments(&self, names: &[String]) -> Vec<String> {
        let mut out = Vec::new();
        if let Some(i) = self.normal {
            out.push(format!("nx ny nz: {} {} {} (0 0 0 where none)", names[i], names[i + 1], names[i + 2]));
        }
        if let Some(q) = self.quality {
            out.push(format!("quality: {}", names[q]));
        }
        if let Some(c) = &self.color {
            out.push(format!(
                "red green blue: {} from -{} (blue) through 0 (light grey) to {} (red); no value or flagged: grey {}",
                c.name, c.range, c.range, NEUTRAL[0]
            ));
        }
        out
    }

    /// The normal and colour of a row of values (the quality is the row's value at
    /// [`View::quality`]).
    pub fn of(&self, row: &[f32]) -> ([f32; 3], [u8; 3]) {
        let normal = self.normal.map(|i| [row[i], row[i + 1], row[i + 2]]).filter(|n| n.iter().all(|x| x.is_finite())).unwrap_or([0.0; 3]);
        let colour = self.color.as_ref().map_or(NEUTRAL, |c| {
            let flagged = c.cover.is_some_and(|cv| (row[cv] as f64) < COVERED);
            if flagged { NEUTRAL } else { diverging(row[c.column] / c.range) }
        });
        (normal, colour)
    }
}

/// The short names of `names`' first-scale fields (`H` for `ball_H_r0`, `feature` for `feature_r0`).
fn short_names(names: &[String]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for n in names {
        if let Some(stem) = n.strip_suffix("_r0") {
            let s = stem.split_once('_').map_or(stem, |(_, f)| f).to_owned();
            if !out.contains(&s) {
                out.push(s);
            }
        }
    }
    out
}

/// The `cover` column's name of the estimator and scale of record field `name`
/// (`<estimator>_<field>_r<s>`), if it is one.
pub fn cover_of(name: &str) -> Option<String> {
    let (est, rest) = name.split_once('_')?;
    let (_, scale) = rest.rsplit_once("_r")?;
    Some(format!("{est}_cover_r{scale}"))
}

/// The 98th percentile of |value| of column `c` over up to 2²⁰ vertices at a fixed stride
/// ([`symmetric_range`]).
fn range(vals: &dyn VertexValues, n: usize, c: usize) -> f32 {
    let stride = n.div_ceil(1 << 20).max(1);
    let mut row = vec![0f32; vals.names().len()];
    symmetric_range((0..n).step_by(stride).map(|v| {
        vals.values(v, &mut row);
        row[c]
    }))
}

/// The 98th percentile of |value| over the finite `values` (the largest |value| when that is 0,
/// 1 when there is no positive finite value): the value the colour map's ends stand for.
pub fn symmetric_range(values: impl Iterator<Item = f32>) -> f32 {
    let mut abs: Vec<f32> = values.map(f32::abs).filter(|x| x.is_finite()).collect();
    if abs.is_empty() {
        return 1.0;
    }
    let k = ((abs.len() - 1) as f64 * 0.98).round() as usize;
    let (_, p, _) = abs.select_nth_unstable_by(k, f32::total_cmp);
    let p = *p;
    let max = abs.iter().copied().fold(0.0, f32::max);
    if p > 0.0 {
        p
    } else if max > 0.0 {
        max
    } else {
        1.0
    }
}

/// The cool-warm diverging map (Moreland 2009, as matplotlib's `coolwarm` samples it) at t in
/// [-1, 1]: blue at -1, light grey at 0, red at 1; clamped outside; [`NEUTRAL`] for NaN.
pub fn diverging(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] =
        [[59.0, 76.0, 192.0], [141.0, 176.0, 254.0], [221.0, 221.0, 221.0], [244.0, 154.0, 123.0], [180.0, 4.0, 38.0]];
    if t.is_nan() {
        return NEUTRAL;
    }
    let u = (t.clamp(-1.0, 1.0) + 1.0) * 2.0;
    let i = (u.floor() as usize).min(3);
    let f = u - i as f32;
    std::array::from_fn(|k| (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rows(Vec<String>, Vec<Vec<f32>>);
    impl VertexValues for Rows {
        fn names(&self) -> &[String] {
            &self.0
        }
        fn values(&self, v: usize, out: &mut [f32]) {
            out.copy_from_slice(&self.1[v]);
        }
    }

    #[test]
    fn short_and_full_names_find_their_columns() {
        let names: Vec<String> =
            ["ball_k1_r0", "ball_H_r0", "sphere_H_r0", "ball_H_r1", "feature_r0", "ridge_persistence"].map(String::from).to_vec();
        assert_eq!(column(&names, "H"), Some(1));
        assert_eq!(column(&names, "ball_H_r1"), Some(3));
        assert_eq!(column(&names, "sphere_H_r0"), Some(2));
        assert_eq!(column(&names, "feature"), Some(4));
        assert_eq!(column(&names, "ridge_persistence"), Some(5));
        assert_eq!(column(&names, "k2"), None);
        assert_eq!(column(&names, "all_H"), None, "a short name is a whole field name");
        assert_eq!(short_names(&names), ["k1", "H", "feature"]);
    }

    /// The map is blue, light grey and red at -1, 0 and 1, symmetric in brightness about 0,
    /// clamped outside; the range is the 98th percentile of |value|; flagged, NaN and
    /// no-normal rows get the neutral colour and a zero normal.
    #[test]
    fn colours_are_symmetric_about_zero_and_flagged_rows_neutral() {
        assert_eq!(diverging(-1.0), [59, 76, 192]);
        assert_eq!(diverging(0.0), [221, 221, 221]);
        assert_eq!(diverging(1.0), [180, 4, 38]);
        assert_eq!(diverging(7.0), diverging(1.0));
        assert_eq!(diverging(f32::NAN), NEUTRAL);
        let sum = |c: [u8; 3]| c.iter().map(|&x| x as i32).sum::<i32>();
        for t in [0.1, 0.3, 0.5, 0.8] {
            assert!(diverging(t)[0] > diverging(t)[2] && diverging(-t)[2] > diverging(-t)[0], "{t}");
            assert!((sum(diverging(t)) - sum(diverging(-t))).abs() < 90, "{t}");
        }
        let names: Vec<String> = ["ball_H_r0", "ball_nx_r0", "ball_ny_r0", "ball_nz_r0", "ball_cover_r0"].map(String::from).to_vec();
        let mut rows: Vec<Vec<f32>> = (0..100).map(|i| vec![i as f32 - 50.0, 0.0, 0.0, 1.0, 1.0]).collect();
        rows[7][4] = 0.5;
        rows[8][0] = f32::NAN;
        rows[8][1] = f32::NAN;
        let vals = Rows(names.clone(), rows.clone());
        let view = View::new(&vals, 100, Some("H"), Some("ball_H_r0")).unwrap();
        assert_eq!(view.normal, Some(1));
        let c = view.color.as_ref().unwrap();
        assert_eq!((c.column, c.cover, c.range), (0, Some(4), 49.0));
        assert_eq!((view.quality, view.of(&rows[99])), (Some(0), ([0.0, 0.0, 1.0], diverging(1.0))));
        assert_eq!(view.of(&rows[50]).1, diverging(0.0));
        assert_eq!(view.of(&rows[7]).1, NEUTRAL);
        assert_eq!(view.of(&rows[8]), ([0.0; 3], NEUTRAL));
        assert!(View::new(&vals, 100, Some("k7"), None).unwrap_err().to_string().contains("--quality k7: no such output field"));
    }
}
