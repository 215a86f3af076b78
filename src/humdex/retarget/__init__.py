"""Retargeting human motion onto the robot: body IK, the TWIST2 command, and the hands."""
