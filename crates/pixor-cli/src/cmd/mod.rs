//! One module per subcommand.

pub mod detect;
pub mod export;
pub mod inspect;
