"""Demonstration recording: episodes on disk, LeRobot export, repair and viewing."""
