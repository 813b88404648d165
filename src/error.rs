//! The crate's error: one enum over the modules' typed errors, each of which names the file,
//! the element, the parameter or the job file concerned and says what to do.

/// Any error of the library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A mesh file could not be read.
    #[error(transparent)]
    Mesh(#[from] crate::mesh::MeshError),
    /// Parameters were refused.
    #[error(transparent)]
    Param(#[from] crate::job::params::ParamError),
    /// A job could not run.
    #[error(transparent)]
    Job(#[from] crate::job::dir::JobError),
    /// A plan could not be made.
    #[error(transparent)]
    Plan(#[from] crate::job::plan::PlanError),
    /// An output could not be written.
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    /// A result file could not be read back.
    #[error(transparent)]
    Result(#[from] crate::store::schema::ResultError),
    /// Principal curves could not be traced.
    #[error(transparent)]
    Curves(#[from] crate::curves::CurvesError),
    /// A preview could not be rendered.
    #[error(transparent)]
    Render(#[from] crate::output::render::RenderError),
    /// The worker threads could not be started.
    #[error("starting {threads} worker threads: {cause}")]
    Threads {
        /// Threads asked for.
        threads: usize,
        /// The cause.
        cause: String,
    },
}

/// Runs `f` on a pool of `threads` workers (`None`: the global pool, all cores).
pub fn with_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T, Error> {
    match threads {
        None => Ok(f()),
        Some(n) => {
            let pool =
                rayon::ThreadPoolBuilder::new().num_threads(n).build().map_err(|e| Error::Threads { threads: n, cause: e.to_string() })?;
            Ok(pool.install(f))
        }
    }
}
