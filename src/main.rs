use clap::{Parser, Subcommand};

/// dct-bench: a real-time hardware-in-the-loop test bench for dual-clutch transmission TCUs.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the bench version and exit.
    Version,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Version => println!("dct-bench {}", env!("CARGO_PKG_VERSION")),
    }
    Ok(())
}
