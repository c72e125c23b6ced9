"""gearbox_sim_node: nonlinear gear-shaft-bearing dynamics (library) and its ROS 2 node."""
__version__ = "0.1.0"
