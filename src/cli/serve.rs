//! `glovetrack serve`: the HTTP and WebSocket service (INTERFACES §4).

use super::CliError;
use crate::server::access::TokenFileError;
use crate::server::{ServerConfig, StartError};

#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    #[command(flatten)]
    pub config: ServerConfig,
}

pub fn run(args: ServeArgs) -> Result<(), CliError> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Other(format!("cannot start the runtime: {e}")))?;
    runtime
        .block_on(crate::server::run(args.config))
        .map_err(|e| match e {
            StartError::Tokens(TokenFileError::Invalid { .. }) => CliError::Input(e.to_string()),
            _ => CliError::Other(e.to_string()),
        })
}
