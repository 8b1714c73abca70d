//! Run the remesher's last-resort untangle on a mesh file and print its report:
//! `cargo run --release -p cellmesh-core --example untangle_check -- IN`.
mod common;
use cellmesh_core::algo::intersection_removal::{
    remove_self_intersections, ComponentContacts, IntersectionRemovalOptions,
};
fn main() {
    let args = common::args(1, "usage: untangle_check IN");
    let mesh = common::read_mesh(&args[0]);
    let opts = IntersectionRemovalOptions {
        contacts: ComponentContacts::Separate,
        ..Default::default()
    };
    match remove_self_intersections(&mesh, &opts) {
        Ok((_, rep)) => println!("{rep:#?}"),
        Err(e) => println!("error: {e}"),
    }
}
