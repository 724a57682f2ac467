"""imu_driver: see package.xml for what it holds."""
