"""What the nodes decide, without ROS: when and how a re-plan switches, how a request is judged, the audit.

The nodes (``nodes/``) only take parameters and messages, call these functions and publish what
they return; every rule here has a ROS-free unit test (``test/operations``).
"""
