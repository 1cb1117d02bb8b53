"""Simulator of the TED array: physics (plant), board firmware emulation, ROS 2 node shell."""
