//! Error types of the library. Every error names the file, key or value at fault and,
//! where it can, what would be valid.

use std::path::PathBuf;

/// Errors of scene input: the scene file, its values and the meshes it names.
///
/// All of these are the user's to fix; the CLI maps them to exit code 2.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The scene file could not be read.
    #[error("cannot read scene file {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The TOML could not be parsed or did not match the format (unknown key, wrong type).
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    /// The file declares a format version this build does not read.
    #[error("{origin}: unsupported scene format {found}; this version of thaw reads format 1")]
    Version { origin: String, found: String },
    /// A value is out of its valid range, or keys contradict each other.
    #[error("{origin}: {key}: {message}")]
    Invalid {
        origin: String,
        key: String,
        message: String,
    },
    /// A mesh file is missing, unreadable or contains no usable geometry.
    #[error("{origin}: {key}: mesh {path}: {message}")]
    Mesh {
        origin: String,
        key: String,
        path: PathBuf,
        message: String,
    },
    /// No built-in scene has this name.
    #[error("no built-in scene named '{name}'; built-in scenes: {known}")]
    UnknownBuiltin { name: String, known: String },
}

/// Errors raised while setting up or running a simulation.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The scene would need more particles than allowed.
    #[error(
        "the scene would voxelise to about {count} particles (estimated from the objects' \
         sizes before allocating any), more than the limit of {limit} (--max-particles); \
         a particle_spacing of {suggested_spacing:.3e} m or larger would fit"
    )]
    TooManyParticles {
        count: u64,
        limit: u64,
        suggested_spacing: f64,
    },
    /// The time step the parameters demand is absurdly small.
    #[error("{0}")]
    TimeStep(String),
    /// The run became unstable (non-finite or exploding values).
    #[error("{0}")]
    Unstable(String),
}

/// Errors writing or reading output files.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
}
