//! Subcommands of the `sandhom` binary, one file each.

pub mod demo;
pub mod mass;

use sandhom::grain::GrainError;

/// 2 for an error caused by the user's input, 1 otherwise.
pub fn exit_code(err: &anyhow::Error) -> u8 {
    if err
        .chain()
        .any(|e| e.is::<GrainError>() || e.is::<InputError>())
    {
        2
    } else {
        1
    }
}

/// A fault in the command line itself that clap cannot see (a flag that does not apply).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);
