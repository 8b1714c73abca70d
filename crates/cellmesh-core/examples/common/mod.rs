//! Scaffolding shared by the examples (`mod common;`): command-line arguments that exit with a
//! message when they are wrong, and reading the input mesh.

// each example uses a part
#![allow(dead_code)]

use std::path::Path;
use std::str::FromStr;

use cellmesh_core::{io, SurfaceMesh};

/// The command-line arguments after the program name; with fewer than `min` of them, print
/// `usage` and exit with status 2.
pub fn args(min: usize, usage: &str) -> Vec<String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < min {
        eprintln!("{usage}");
        std::process::exit(2);
    }
    args
}

/// Print `unknown option {option}` and exit with status 2.
pub fn unknown_option(option: &str) -> ! {
    eprintln!("unknown option {option}");
    std::process::exit(2);
}

/// The number after the option `args[i]`, or exit with status 2 saying that the option needs one.
pub fn number_after<T: FromStr>(args: &[String], i: usize) -> T {
    args.get(i + 1)
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| {
            eprintln!("{} needs a number", args[i]);
            std::process::exit(2);
        })
}

/// The mesh in the file `path`, or print the error and exit with status 1.
pub fn read_mesh(path: &str) -> SurfaceMesh {
    io::read(Path::new(path)).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1);
    })
}
