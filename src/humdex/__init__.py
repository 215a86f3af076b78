"""humdex: humanoid whole-body dexterous teleoperation, data collection and imitation learning."""

__version__ = "0.1.0"
