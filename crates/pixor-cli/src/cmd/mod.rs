//! One module per subcommand.

pub mod backend_args;
pub mod bench;
pub mod detect;
pub mod eval;
pub mod export;
pub mod inspect;
pub mod render;
pub mod simulate;
pub mod verify;
