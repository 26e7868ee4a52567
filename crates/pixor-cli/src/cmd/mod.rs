//! One module per subcommand.

pub mod backend_args;
pub mod detect;
pub mod eval;
pub mod export;
pub mod inspect;
pub mod render;
pub mod verify;
