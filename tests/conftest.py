"""Test-session settings: single-threaded BLAS (the machines are small and shared, and one thread makes the
dense eigen-solves of the 252-DOF model fast and repeatable), DDS on loopback with a domain of its own."""

import os
import random

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(101, 200)))
