# Parameters of the simulator node (`ros2 run ted_array_driver sim`).
/**:
  ros__parameters:
    can_interface: virtual     # python-can interface: virtual (one process), udp_multicast (test namespace), socketcan (vcan)
    can_channel: ted_array     # python-can channel
    can_fd: false              # CAN FD profile
    seed: 1                    # random seed: manufacturing spread, noise; the run is deterministic given it
    rate_factor: 1.0           # simulated seconds per wall-clock second (1.0 = real time)
