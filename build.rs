// The `design` feature solves the observer LMIs with clarabel, whose PSD cones call LAPACK/BLAS
// (dsyevr, dgesdd, dpotrf, dgemm, ...). We link the system OpenBLAS (libopenblas-dev) rather than
// building one: see docs/lmi.md §1.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_DESIGN").is_some() {
        println!("cargo:rustc-link-lib=dylib=openblas");
    }
}
