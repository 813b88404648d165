//! What the user typed: the clap definitions of every command and flag, with their help and
//! defaults, and their conversion into the library's parameter types. No I/O happens here.

use crate::estimate::Estimator;
use crate::integrate::Integrator;
use crate::job::budget;
use crate::job::dir::{JobOptions, Shard};
use crate::job::params::{DEFAULT_VOXELS_PER_RADIUS, Params, Radius};
use crate::output::Format;
use crate::output::view::Pick;
use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// The command line.
#[derive(Parser, Debug)]
#[command(
    name = "iicurv",
    version,
    about = "Principal curvatures, features and principal curves of large triangle meshes from integral invariants"
)]
pub struct Args {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Principal curvatures of a PLY mesh at one or more scales from the ball, sphere, patch or
    /// curve neighbourhoods (streaming, resumable, shardable).
    Curvature(CurvatureArgs),
    /// Writes the output of a job directory whose tiles are all done (after `--shard` runs).
    Merge(MergeArgs),
    /// Ridges and ravines at several scales and their persistence (Section 3.1): the curvature
    /// job, then a per-vertex classification relative to 1/r.
    Features(FeaturesArgs),
    /// Principal curves at scale r (Section 3.2): the curvature job with the offset-robust
    /// ball, then curves of d1 and/or d2 traced on the mesh, as PLY polylines or OBJ lines.
    Curves(CurvesArgs),
    /// Generates a closed test surface, runs the whole pipeline and reports the error against
    /// the exact curvature.
    Demo(DemoArgs),
    /// A PNG preview of a result: four views coloured by a field (grey where there is no value
    /// or the vertex is flagged), a colour bar with its unit, and curves drawn over it.
    Render(RenderArgs),
    /// Prints a shell completion script (bash, zsh, fish, elvish, powershell) on stdout.
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Prints the man page (roff) on stdout: `iicurv man > iicurv.1`.
    Man,
}

/// Output formats of per-vertex results.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum OutFormat {
    /// PLY with the mesh and the values as vertex properties.
    Ply,
    /// A CSV table `vertex,x,y,z,<values>`.
    Csv,
}

impl From<OutFormat> for Format {
    fn from(f: OutFormat) -> Format {
        match f {
            OutFormat::Ply => Format::Ply,
            OutFormat::Csv => Format::Csv,
        }
    }
}

fn estimator_parser() -> impl clap::builder::TypedValueParser<Value = Estimator> {
    PossibleValuesParser::new(Estimator::ALL.map(|e| e.cli_name())).map(|s| s.parse::<Estimator>().expect("a possible value"))
}

fn integrator_parser() -> impl clap::builder::TypedValueParser<Value = Integrator> {
    PossibleValuesParser::new(Integrator::ALL.map(|i| i.name())).map(|s| s.parse::<Integrator>().expect("a possible value"))
}

/// How the curvature is computed: the parameters that change results, threads and tiles.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Grid steps per radius: h = r / N. Larger is more accurate and slower (cost ∝ N² for columns).
    #[arg(long, default_value_t = DEFAULT_VOXELS_PER_RADIUS)]
    pub voxels_per_radius: f64,
    /// Moment integrator.
    #[arg(long, default_value = "columns", value_parser = integrator_parser())]
    pub integrator: Integrator,
    /// Neighbourhoods, comma separated: ball (eq. 27), ball-robust (eq. 27 with the vertex's
    /// offset from the surface eliminated, for noisy scans), ball-surface (the ball centred on the
    /// surface seen at scale r, inverted exactly for spheres and cylinders: for noisy scans and coarse meshes), sphere (Thm 4, moments by eq. 22),
    /// sphere-tri (Thm 4 on the paper's hierarchical sphere triangulation), patch (Thm 6, the
    /// mesh inside the ball), curve (Thm 5, where the mesh meets the sphere) and normal-field (the
    /// derivative of the ball's normal field over √2·r: for heavy noise); the sphere ones need
    /// the columns integrator. Default: ball, or ball-surface with --radius auto.
    #[arg(long, value_delimiter = ',', value_parser = estimator_parser())]
    pub estimator: Vec<Estimator>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    pub threads: Option<u16>,
    /// The scanner's viewpoint X,Y,Z (model units): on a surface that is not closed (a range
    /// map) every face is turned to face it and the solid read behind it, as from a PLY `camera`
    /// element, which it overrides. For a range map flipped as a whole.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true, value_parser = point)]
    pub viewpoint: Option<[f64; 3]>,
    /// Tile width in grid columns (columns integrator; default: the widest up to 192 that fits
    /// --memory). Results do not depend on it (byte for byte, tested on every shared mesh).
    #[arg(long, value_parser = clap::value_parser!(i64).range(1..=1 << 20))]
    pub tile_columns: Option<i64>,
}

impl RunArgs {
    /// The library parameters at `radii`, choosing among them per vertex when `auto`; without
    /// `--estimator`, `ball` (`ball-surface` when `auto`).
    pub fn params(&self, radii: &[Radius], auto: bool) -> Params {
        self.params_or(radii, auto, if auto { Estimator::BallSurface } else { Estimator::Ball })
    }

    /// [`RunArgs::params`] with `default` as the estimator when `--estimator` is not given.
    pub fn params_or(&self, radii: &[Radius], auto: bool, default: Estimator) -> Params {
        let estimators = if self.estimator.is_empty() { vec![default] } else { self.estimator.clone() };
        Params {
            radii: radii.to_vec(),
            estimators,
            voxels_per_radius: self.voxels_per_radius,
            integrator: self.integrator,
            auto,
            viewpoint: self.viewpoint,
        }
    }
}

/// A point `X,Y,Z` of three finite numbers.
fn point(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s.split(',').map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}"))).collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        [_, _, _] => Err(format!("{s}: the coordinates must be finite")),
        _ => Err(format!("{s}: give three coordinates X,Y,Z")),
    }
}

/// One item of `--radius`: a radius, a range `a..b`, or `auto`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RadiusItem {
    /// One radius.
    One(Radius),
    /// The ladder from a to b ([`crate::job::params::ladder`]), the radius chosen per vertex.
    Range(Radius, Radius),
}

impl std::str::FromStr for RadiusItem {
    type Err = String;
    fn from_str(s: &str) -> Result<RadiusItem, String> {
        if s.trim() == "auto" {
            let (a, b) = crate::job::params::AUTO_RANGE;
            return Ok(RadiusItem::Range(a, b));
        }
        match s.split_once("..") {
            Some((a, b)) => Ok(RadiusItem::Range(a.parse()?, b.parse()?)),
            None => Ok(RadiusItem::One(s.parse()?)),
        }
    }
}

/// The radii of `--radius` and whether the radius is chosen per vertex (a range or `auto`,
/// which stands alone).
pub fn radii(items: &[RadiusItem]) -> Result<(Vec<Radius>, bool), String> {
    match items {
        [RadiusItem::Range(a, b)] => Ok((crate::job::params::ladder(*a, *b)?, true)),
        _ if items.iter().any(|i| matches!(i, RadiusItem::Range(..))) => {
            Err("--radius auto or a range a..b stands alone: it is the ladder the radius is chosen from".into())
        }
        _ => Ok((
            items
                .iter()
                .map(|i| match i {
                    RadiusItem::One(r) => *r,
                    RadiusItem::Range(..) => unreachable!(),
                })
                .collect(),
            false,
        )),
    }
}

/// Where and how a per-vertex output is written.
#[derive(clap::Args, Debug)]
pub struct OutputArgs {
    /// Output file, .ply or .csv (the format follows the extension); `-` writes CSV to standard
    /// output.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Output format, whatever the extension.
    #[arg(long, value_enum)]
    pub format: Option<OutFormat>,
    /// Write ASCII PLY instead of binary little-endian.
    #[arg(long)]
    pub ascii: bool,
    /// The field in the PLY's standard `quality` property, which viewers colour and filter by:
    /// an output name (ball_H_r1) or a short one (H, k1, k2, K: the first estimator at the first
    /// scale), or none. Default H (features: feature).
    #[arg(long, value_name = "FIELD")]
    pub quality: Option<Pick>,
    /// The field in the PLY's vertex colours (red green blue: blue below 0, light grey at 0,
    /// red above, ends at ±its 98th percentile of |value|; grey where there is no value or the
    /// vertex is flagged); named as for --quality. Default: the --quality default.
    #[arg(long, value_name = "FIELD")]
    pub color: Option<Pick>,
    /// Input vertex properties to carry into the output after the fields, each with its own
    /// name and type: `all`, `color` (red green blue alpha) or names separated by commas
    /// (`color,confidence`). PLY input only. Kept `red green blue`, `quality` or `nx ny nz`
    /// replace the standard properties of those names (the colour map is then not written).
    #[arg(long, value_name = "PROPS")]
    pub keep: Option<crate::output::keep::KeepSpec>,
    /// Begin every field's name with `scalar_`, CloudCompare's mark of a scalar field:
    /// CloudCompare then loads each field as a scalar field without asking (other readers see
    /// the longer names; iicurv's own readers accept both).
    #[arg(long)]
    pub scalar_prefix: bool,
    /// The end-of-run summary and warnings on stderr: a line of text, or JSON objects (one per
    /// warning, then the summary with per-scale percentiles of k1, k2 and H, NaN and flag
    /// counts, stage times and peak memory).
    #[arg(long, value_enum, default_value_t = SummaryMode::Text)]
    pub summary: SummaryMode,
}

/// How the end-of-run summary is printed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SummaryMode {
    /// One line of text (and a line per warning).
    Text,
    /// One JSON object per warning, then one for the summary.
    Json,
}

/// `iicurv curvature`.
#[derive(clap::Args, Debug)]
pub struct CurvatureArgs {
    /// Input mesh: PLY (ASCII or binary), OBJ, OFF or STL, optionally gzip- or zstd-compressed.
    pub input: PathBuf,
    /// Where and how the output is written.
    #[command(flatten)]
    pub out: OutputArgs,
    /// Kernel radii, comma separated: world units, or a percentage of the bounding-box diagonal
    /// (2%). `auto`, or a range such as `0.5%..8%`, chooses the radius per vertex from a ladder
    /// of radii a factor √2 apart (auto: 1%..16%), written as the `_auto` fields.
    #[arg(long, value_delimiter = ',', required = true)]
    pub radius: Vec<RadiusItem>,
    /// How the curvature is computed.
    #[command(flatten)]
    pub run: RunArgs,
    /// The job directory and its options.
    #[command(flatten)]
    pub opts: JobOpts,
    /// Exit with an error (after writing the output) when more than P per cent of the vertices
    /// have no value at some scale; flagged vertices have values and do not count.
    #[arg(long, value_name = "P")]
    pub max_nan: Option<f64>,
    /// Print the plan (grid, tiles, bytes per stage, time estimate) and exit without running.
    #[arg(long)]
    pub plan: bool,
    /// Run only shard K of N (tiles K-1 mod N) in the shared --job directory; the last shard to
    /// finish writes the output (or run `iicurv merge`).
    #[arg(long)]
    pub shard: Option<Shard>,
}

/// Progress output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ProgressMode {
    /// Bars when stderr is a terminal, else nothing.
    Auto,
    /// Bars.
    Bar,
    /// One JSON object per line on stderr.
    Json,
    /// Nothing.
    None,
}

/// How a command runs its curvature job: directory, restart, memory, progress.
#[derive(clap::Args, Debug)]
pub struct JobOpts {
    /// Job directory: makes the run resumable (rerun the same command after a kill) and
    /// shardable. It must be new, empty, or a job directory. Without it a temporary job
    /// directory next to the output is used and removed.
    #[arg(long)]
    pub job: Option<PathBuf>,
    /// Discard an existing job directory made for another input or other parameters.
    #[arg(long)]
    pub restart: bool,
    /// Memory budget (e.g. 1GiB, 800MiB); sets the tile size. Default: half the available RAM.
    #[arg(long, value_parser = budget::parse_size)]
    pub memory: Option<u64>,
    /// Progress: bars on a terminal (auto), JSON lines on stderr (json), or none.
    #[arg(long, value_enum, default_value_t = ProgressMode::Auto)]
    pub progress: ProgressMode,
}

impl JobOpts {
    /// The library's job options, with the tile width `tile_columns`.
    pub fn job_options(&self, tile_columns: Option<i64>) -> JobOptions {
        JobOptions { tile_columns, memory: self.memory.unwrap_or_else(budget::default_budget), restart: self.restart }
    }
}

/// `iicurv features`.
#[derive(clap::Args, Debug)]
pub struct FeaturesArgs {
    /// The curvature job.
    #[command(flatten)]
    pub job: CurvatureArgs,
    /// Threshold τ on the dimensionless strengths r·(k1 − max(k2, 0)) (ridge) and
    /// r·(min(k1, 0) − k2) (ravine); the first --estimator gives k1, k2.
    #[arg(long, default_value_t = crate::features::DEFAULT_THRESHOLD)]
    pub threshold: f64,
}

/// Which principal direction field to trace.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FamilyArg {
    /// Curves along d1, the direction of k1.
    #[value(name = "1")]
    One,
    /// Curves along d2 (the rulings of a developable surface).
    #[value(name = "2")]
    Two,
    /// Both families.
    Both,
}

/// Where curve points are placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PlaceArg {
    /// On the scanned mesh's triangles.
    Scan,
    /// On the surface seen at scale r (the mesh less each vertex's offset): smooth curves on a
    /// noisy scan, up to about the noise off the mesh.
    Smooth,
}

/// Output formats of curves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum CurveFormat {
    /// Binary PLY: vertex (x, y, z, family, scale, k1, k2, curve, straightness) and edge elements.
    Ply,
    /// Wavefront OBJ `l` lines.
    Obj,
}

/// `iicurv curves`.
#[derive(clap::Args, Debug)]
pub struct CurvesArgs {
    /// Input mesh: PLY (ASCII or binary), OBJ, OFF or STL, optionally gzip- or zstd-compressed.
    pub input: PathBuf,
    /// Output file: .ply (polylines) or .obj (lines).
    #[arg(short, long)]
    pub output: PathBuf,
    /// The scale r: world units, or a percentage of the bounding-box diagonal (2%).
    #[arg(long)]
    pub radius: Radius,
    /// Which principal direction field to trace.
    #[arg(long, value_enum, default_value_t = FamilyArg::Both)]
    pub family: FamilyArg,
    /// Separation between neighbouring curves of a family (world units or %); default r.
    #[arg(long)]
    pub spacing: Option<Radius>,
    /// Longest curve (world units or %); default 4 × the bounding-box diagonal.
    #[arg(long)]
    pub max_length: Option<Radius>,
    /// Curves stop at vertices whose ball covered less than this share of its disc with the
    /// surface (the curvature output's flag, `cover`); lower it to trace on, with approximate
    /// directions, near holes and rims.
    #[arg(long, default_value_t = crate::store::schema::COVERED)]
    pub min_cover: f64,
    /// Where the curve points lie.
    #[arg(long, value_enum, default_value_t = PlaceArg::Scan)]
    pub on: PlaceArg,
    /// Output format, whatever the extension (default: from the extension, .ply or .obj).
    #[arg(long, value_enum)]
    pub format: Option<CurveFormat>,
    /// How the curvature is computed (one estimator, whose directions are traced; default
    /// ball-robust). The threads also trace; the curves do not depend on them.
    #[command(flatten)]
    pub run: RunArgs,
    /// The job directory and its options.
    #[command(flatten)]
    pub opts: JobOpts,
    /// Print the plan of the curvature job and the tracing's memory, and exit without running.
    #[arg(long)]
    pub plan: bool,
    /// The input is a result PLY of `iicurv curvature`: trace its records at the scale whose
    /// radius is --radius instead of running the curvature job.
    #[arg(long)]
    pub from_result: bool,
    /// The end-of-run summary and warnings on stderr: a line of text, or JSON objects (one per
    /// warning, then the summary: curves, ends by reason, length, times, memory).
    #[arg(long, value_enum, default_value_t = SummaryMode::Text)]
    pub summary: SummaryMode,
}

/// `iicurv merge`.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// The job directory shared by the shards.
    #[arg(long)]
    pub job: PathBuf,
    /// Where and how the output is written.
    #[command(flatten)]
    pub out: OutputArgs,
    /// Memory budget for tiles that must be recomputed (e.g. 1GiB).
    #[arg(long, value_parser = budget::parse_size)]
    pub memory: Option<u64>,
    /// Progress: bars on a terminal (auto), JSON lines on stderr (json), or none.
    #[arg(long, value_enum, default_value_t = ProgressMode::Auto)]
    pub progress: ProgressMode,
}

/// `iicurv render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// A result of `iicurv curvature` (PLY, possibly .zst).
    pub result: PathBuf,
    /// The PNG to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The field to colour by: an output name (ball_K_r1) or a short one (H, k1, k2, K: the
    /// first estimator at the first scale).
    #[arg(long, default_value = "H")]
    pub field: String,
    /// Curves to draw over the surface: the output of `iicurv curves` (PLY or OBJ).
    #[arg(long)]
    pub curves: Option<PathBuf>,
    /// Pixels per view (the image is 2 × size + 260 wide, 2 × size high).
    #[arg(long, default_value_t = 512, value_parser = clap::value_parser!(u16).range(128..=4096))]
    pub size: u16,
}

/// `iicurv demo`.
#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Where to write the result PLY.
    #[arg(short, long, default_value = "iicurv-demo.ply")]
    pub output: PathBuf,
    /// How the curvature is computed.
    #[command(flatten)]
    pub run: RunArgs,
}
