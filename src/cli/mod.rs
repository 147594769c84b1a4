//! Subcommands of the `sandhom` binary, one file each.

pub mod bench;
pub mod dem;
pub mod demo;
pub mod fit;
pub mod mass;
pub mod mpm;
pub mod rve;
pub mod sweep;
#[cfg(feature = "viewer")]
pub mod view;

use sandhom::dem::DemError;
use sandhom::grain::GrainError;
use sandhom::material::CardError;
use sandhom::output::OutputError;
use sandhom::rve::packing::PackingError;
use sandhom::scene::SceneError;

/// 2 for an error caused by the user's input (a file, a field, a value), 1 otherwise (a
/// simulation that blew up, a disk that filled).
pub fn exit_code(err: &anyhow::Error) -> u8 {
    let input = |e: &(dyn std::error::Error + 'static)| {
        e.is::<GrainError>()
            || e.is::<InputError>()
            || e.is::<SceneError>()
            || e.is::<PackingError>()
            || e.is::<CardError>()
            || e.is::<sandhom::rve::sweep::SweepError>()
            || matches!(
                e.downcast_ref::<sandhom::rve::lab::TestError>(),
                Some(sandhom::rve::lab::TestError::TooShort { .. })
            )
            || matches!(
                e.downcast_ref::<sandhom::output::OutputError>(),
                Some(OutputError::IsInput { .. } | OutputError::Occupied { .. })
            )
            || matches!(
                e.downcast_ref::<sandhom::mpm::MpmError>(),
                Some(sandhom::mpm::MpmError::Invalid(_))
            )
            || matches!(
                e.downcast_ref::<DemError>(),
                Some(DemError::Invalid(_) | DemError::CellTooSmall { .. })
            )
    };
    if err.chain().any(input) { 2 } else { 1 }
}

/// A fault in the command line itself that clap cannot see (a flag that does not apply).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);
