//! gyro-bag: gyro-import under the name it had when it read ROS recordings alone (contract
//! section 9.1: "gyro-bag is the same program under its old name").

fn main() -> std::process::ExitCode {
    gyro_import::main("gyro-bag")
}
