//! gyro-import: other systems' recordings as record streams (contract section 9.1).

fn main() -> std::process::ExitCode {
    gyro_import::main("gyro-import")
}
