# Parameters of the driver node (`ros2 run ted_array_driver driver`).
# These are the defaults the node declares; override with --ros-args -p name:=value or
# --params-file. Descriptions and valid ranges: ted_array_driver/config.py, README.
/**:
  ros__parameters:
    can_interface: virtual     # python-can interface: socketcan on the robot; virtual, udp_multicast against the sim
    can_channel: ted_array     # python-can channel: can0 on the robot
    can_bitrate: 1000000       # nominal bitrate, bit/s
    can_fd: false              # CAN FD profile (48-byte reports at 200 Hz)
