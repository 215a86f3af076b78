"""Mocap sources: BVH files, IMU suits, gloves, replay and the synthetic operator, all producing HumanFrames or hand keypoints."""
