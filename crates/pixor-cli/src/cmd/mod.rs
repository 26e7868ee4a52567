//! One module per subcommand.

pub mod bench;
pub mod detect;
pub mod eval;
pub mod export;
pub mod inspect;
pub mod render;
pub mod runtime_args;
pub mod simulate;
pub mod verify;
