//! `balancebot`: model analysis, simulation runs, node launches, comparisons and bag tools for
//! the two-wheeled self-balancing robot of the paper (see [`balancebot::cli`]).

fn main() -> std::process::ExitCode {
    balancebot::cli::main()
}
