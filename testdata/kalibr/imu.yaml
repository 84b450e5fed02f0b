# IMU noise from gyro-allan's report, in Kalibr's units (the largest axis of each sensor).
gyroscope_noise_density: 8.730288818206865e-5   # rad/s/sqrt(Hz)
gyroscope_random_walk: 3.41155829772791e-5   # rad/s^2/sqrt(Hz)
accelerometer_noise_density: 9.797914513031876e-4   # m/s^2/sqrt(Hz)
accelerometer_random_walk: 1.0455510965052643e-3   # m/s^3/sqrt(Hz)
update_rate: 100.0
rostopic: /imu0
