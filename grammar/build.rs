//! Builds the lalrpop grammar in `grammar/` into `$OUT_DIR/cal.rs`.
fn main() {
    lalrpop::Configuration::new()
        .set_in_dir("grammar")
        .set_out_dir(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"))
        .emit_rerun_directives(true)
        .process()
        .expect("the grammar in grammar/cal.lalrpop does not build");
    println!("cargo:rerun-if-changed=grammar");
}
