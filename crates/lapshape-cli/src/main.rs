//! The `lapshape` command-line tool: a thin layer over the `lapshape` library.

fn main() {
    std::process::exit(0);
}
