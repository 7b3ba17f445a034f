//! Compiles `proto/gcda/v1/policy.proto` with protox (a pure-Rust protobuf compiler, so no `protoc`
//! is needed on the build machine) and generates the tonic server and client.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto");
    let fds = protox::compile(["gcda/v1/policy.proto"], ["proto"])?;
    tonic_prost_build::configure()
        .build_server(true)
        .build_client(true)
        .compile_fds(fds)?;
    Ok(())
}
