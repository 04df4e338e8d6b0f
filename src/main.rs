use clap::Parser;

fn main() {
    let cli = untether::cli::Cli::parse();
    match untether::app::run(cli) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("untether: {}", untether::app::error_text(&e));
            std::process::exit(2);
        }
    }
}
