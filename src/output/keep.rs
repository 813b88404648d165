//! Input vertex properties carried into the output on request (`--keep`): the scan's colours,
//! a scanner's confidence or intensity, any scalar vertex property of a PLY input, written
//! with its own name and type after the output's fields.
//!
//! What is kept is decided before the job runs ([`resolve`]), so that a missing property is
//! refused at once and not after the whole computation. The values are read from the input in
//! vertex order while the output is written ([`Kept`], over [`VertexRows`]): nothing is held in
//! memory, and nothing is copied into the job directory. A kept property with the name of a
//! standard one (`nx ny nz`, `quality`, `red green blue`) replaces it: keeping the scan's
//! colours means viewers show them, and the curvature colour map is not written.

use crate::mesh::MeshError;
use crate::mesh::ply_props::{VertexProperty, VertexRows, vertex_properties};
use crate::output::view::{Pick, View};
use std::io;
use std::path::{Path, PathBuf};

/// What `--keep` asks for: every scalar vertex property, or these names (`color` stands for
/// `red green blue alpha`, those the input has).
#[derive(Clone, Debug, PartialEq)]
pub enum KeepSpec {
    /// Every scalar vertex property but `x y z` and those named like an output field.
    All,
    /// The named ones.
    Names(Vec<String>),
}

impl std::str::FromStr for KeepSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<KeepSpec, String> {
        let names: Vec<String> = s.split(',').map(|n| n.trim().to_owned()).filter(|n| !n.is_empty()).collect();
        match names.as_slice() {
            [] => Err("give `all`, `color` or property names separated by commas".into()),
            [a] if a == "all" => Ok(KeepSpec::All),
            _ if names.iter().any(|n| n == "all") => Err("`all` keeps every property; give it alone".into()),
            _ => Ok(KeepSpec::Names(names)),
        }
    }
}

/// The colour properties `color` stands for.
const COLOUR: [&str; 4] = ["red", "green", "blue", "alpha"];

/// Why `--keep` cannot be done.
#[derive(Debug, thiserror::Error)]
pub enum KeepError {
    /// The input could not be read as PLY.
    #[error("--keep reads the vertex properties of PLY input: {0}")]
    Input(#[from] MeshError),
    /// A named property is not in the input.
    #[error("--keep {name}: {path} has no vertex property '{name}' (it has: {have})")]
    Missing {
        /// The input.
        path: PathBuf,
        /// The name asked for.
        name: String,
        /// The scalar vertex properties it has.
        have: String,
    },
    /// A named property would be written twice.
    #[error("--keep {name}: {why}")]
    Clash {
        /// The name asked for.
        name: String,
        /// What else writes it.
        why: String,
    },
    /// The input is not the one the job read.
    #[error("--keep: {path} has changed since the job read it ({what}); rerun with --restart")]
    Changed {
        /// The input.
        path: PathBuf,
        /// What differs.
        what: String,
    },
}

/// The properties of `input` that `spec` keeps (none without one), given the output's field names and the
/// `--quality` and `--color` choices (a kept `quality` or colour clashes with one asked for by
/// name).
pub fn resolve(
    spec: Option<&KeepSpec>,
    input: &Path,
    fields: &[String],
    quality: &Pick,
    color: &Pick,
) -> Result<Vec<VertexProperty>, KeepError> {
    let Some(spec) = spec else { return Ok(Vec::new()) };
    let (_, _, props) = vertex_properties(input)?;
    let clash = |name: &str, why: &str| KeepError::Clash { name: name.to_owned(), why: why.to_owned() };
    let kept = match spec {
        KeepSpec::All => props.into_iter().filter(|p| !["x", "y", "z"].contains(&p.name.as_str()) && !fields.contains(&p.name)).collect(),
        KeepSpec::Names(names) => {
            let mut kept: Vec<VertexProperty> = Vec::new();
            for n in names {
                let found: Vec<&VertexProperty> = if n == "color" {
                    props.iter().filter(|p| COLOUR.contains(&p.name.as_str())).collect()
                } else {
                    props.iter().filter(|p| p.name == *n).collect()
                };
                if found.is_empty() {
                    let have = props.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(" ");
                    return Err(KeepError::Missing { path: input.to_owned(), name: n.clone(), have });
                }
                if ["x", "y", "z"].contains(&n.as_str()) {
                    return Err(clash(n, "x y z are always written"));
                }
                if fields.contains(n) {
                    return Err(clash(n, "this run writes an output field of that name"));
                }
                for p in found {
                    if !kept.contains(p) {
                        kept.push(p.clone());
                    }
                }
            }
            kept
        }
    };
    let has = |n: &str| kept.iter().any(|p| p.name == n);
    if has("quality") && matches!(quality, Pick::Field(_)) {
        return Err(clash("quality", "--quality also writes the quality property; give --quality none or do not keep it"));
    }
    if COLOUR[..3].iter().any(|c| has(c)) && matches!(color, Pick::Field(_)) {
        return Err(clash("red green blue", "--color also writes the vertex colours; give --color none or do not keep them"));
    }
    Ok(kept)
}

/// `view` without the standard properties that kept ones replace.
pub fn without_kept(view: View, kept: &[VertexProperty]) -> View {
    let has = |names: &[&str]| kept.iter().any(|p| names.contains(&p.name.as_str()));
    View {
        normal: view.normal.filter(|_| !has(&["nx", "ny", "nz"])),
        quality: view.quality.filter(|_| !has(&["quality"])),
        color: view.color.filter(|_| !has(&COLOUR[..3])),
    }
}

/// The kept properties of an input, read in vertex order while the output is written.
pub struct Kept {
    props: Vec<VertexProperty>,
    rows: Option<VertexRows>,
    row: Vec<f64>,
}

impl Kept {
    /// Nothing kept.
    pub fn none() -> Kept {
        Kept { props: Vec::new(), rows: None, row: Vec::new() }
    }

    /// The properties `props` of `input`, which must still have `vertices` vertices and the
    /// properties with the types that [`resolve`] found.
    pub fn open(input: &Path, props: Vec<VertexProperty>, vertices: usize) -> Result<Kept, KeepError> {
        if props.is_empty() {
            return Ok(Kept::none());
        }
        let names: Vec<String> = props.iter().map(|p| p.name.clone()).collect();
        let changed = |what: String| KeepError::Changed { path: input.to_owned(), what };
        let rows = VertexRows::open(input, &names).map_err(|e| changed(e.to_string()))?;
        if rows.len() != vertices {
            return Err(changed(format!("{} vertices, the job has {vertices}", rows.len())));
        }
        if let Some((p, now)) = props.iter().zip(rows.properties()).find(|(p, now)| *p != now) {
            return Err(changed(format!("{} is {}, was {}", p.name, now.ty.name(), p.ty.name())));
        }
        Ok(Kept { row: vec![0.0; props.len()], props, rows: Some(rows) })
    }

    /// The kept properties, in output order.
    pub fn props(&self) -> &[VertexProperty] {
        &self.props
    }

    /// The next vertex's values, beside the properties they are of.
    pub fn next_row(&mut self) -> io::Result<(&[VertexProperty], &[f64])> {
        if let Some(r) = &mut self.rows {
            r.next_row(&mut self.row).map_err(io::Error::other)?;
        }
        Ok((&self.props, &self.row))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::ply_read::Scalar;
    use std::io::Write;

    fn input() -> tempfile::NamedTempFile {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty float quality\nproperty float ball_H_r0\nend_header\n0 0 0 1 2 3 0.5 9\n",
        )
        .unwrap();
        f
    }

    fn names(p: &[VertexProperty]) -> Vec<&str> {
        p.iter().map(|p| p.name.as_str()).collect()
    }

    /// `all` keeps every property but x y z and the run's own fields; `color` the colours; a
    /// missing name or a clash is refused naming it.
    #[test]
    fn resolves_names_and_refuses_clashes() {
        let f = input();
        let fields = vec!["ball_H_r0".to_owned()];
        let r = |s: &str, q: Pick, c: Pick| resolve(Some(&s.parse().unwrap()), f.path(), &fields, &q, &c);
        assert_eq!(names(&r("all", Pick::Default, Pick::Default).unwrap()), ["red", "green", "blue", "quality"]);
        assert_eq!(names(&r("color", Pick::Default, Pick::Default).unwrap()), ["red", "green", "blue"]);
        assert_eq!(names(&r("quality,color,red", Pick::Default, Pick::Default).unwrap()), ["quality", "red", "green", "blue"]);
        let e = r("confidence", Pick::Default, Pick::Default).unwrap_err().to_string();
        assert!(e.contains("no vertex property 'confidence' (it has: x y z red green blue quality ball_H_r0)"), "{e}");
        assert!(r("ball_H_r0", Pick::Default, Pick::Default).unwrap_err().to_string().contains("output field"));
        assert!(r("x", Pick::Default, Pick::Default).unwrap_err().to_string().contains("always written"));
        assert!(r("color", Pick::Default, Pick::Field("k1".into())).unwrap_err().to_string().contains("--color"));
        assert!(r("all", Pick::Field("k1".into()), Pick::Off).unwrap_err().to_string().contains("--quality"));
        assert!("all,red".parse::<KeepSpec>().is_err() && ",".parse::<KeepSpec>().is_err());
    }

    /// Kept properties replace the standard ones of the same names, and only those.
    #[test]
    fn kept_replace_standard_properties() {
        let v = View { normal: Some(0), quality: Some(3), color: None };
        let p = |n: &str| VertexProperty { name: n.into(), ty: Scalar::U8 };
        assert_eq!(without_kept(v.clone(), &[p("red")]), v);
        assert_eq!(without_kept(v.clone(), &[p("quality")]), View { quality: None, ..v.clone() });
        assert_eq!(without_kept(v.clone(), &[p("ny")]), View { normal: None, ..v });
    }
}
