# Default whole-body retargeting of the Unitree G1 (see body_config.py for every key).
# Rotation offsets between the human and the robot are NOT here: they are computed at calibration.

# robot link: canonical human joint whose orientation it follows
orientation_links:
  torso_link: chest
  left_shoulder_yaw_link: left_shoulder
  left_elbow_link: left_elbow
  left_wrist_yaw_link: left_wrist
  right_shoulder_yaw_link: right_shoulder
  right_elbow_link: right_elbow
  right_wrist_yaw_link: right_wrist
  left_hip_yaw_link: left_hip
  left_knee_link: left_knee
  left_ankle_roll_link: left_ankle
  right_hip_yaw_link: right_hip
  right_knee_link: right_knee
  right_ankle_roll_link: right_ankle

# Limb links get weight 0 by default: their direction is the limb-direction task's job, and a
# straight limb at calibration leaves its twist undetermined, so a weighted limb orientation
# would fight the directions. Raise them for sources whose calibration pose bends the limbs.
orientation_weights:
  torso_link: 0.3
  left_shoulder_yaw_link: 0.0
  right_shoulder_yaw_link: 0.0
  left_elbow_link: 0.0
  right_elbow_link: 0.0
  left_wrist_yaw_link: 0.2
  right_wrist_yaw_link: 0.2
  left_hip_yaw_link: 0.0
  right_hip_yaw_link: 0.0
  left_knee_link: 0.0
  right_knee_link: 0.0
  left_ankle_roll_link: 0.1
  right_ankle_roll_link: 0.1

# the feet are flat and point along the toes at calibration (a standing prior)
flat_at_calibration: [left_ankle_roll_link, right_ankle_roll_link]

# canonical keypoint: robot link whose origin is that keypoint (limb-direction tasks and metric).
# Each is a joint centre fixed on the parent limb, as a human joint is (hips on the pelvis...).
# Shoulders and hips are the ROLL links: the visible upper arm and thigh abduct about the roll
# axes (x), which sit 4 cm (shoulder) and 5 cm (hip) outboard of the pitch joints. At the zero
# pose the roll link -> elbow line hangs 5 deg from vertical and roll -> knee 0.4 deg, where the
# pitch-link lines lean out 15 and 9 deg: aligning those with a relaxed human's limbs pulled
# the arms into the torso and the knees inward.
keypoints:
  pelvis: pelvis
  left_shoulder: left_shoulder_roll_link
  left_elbow: left_elbow_link
  left_wrist: left_wrist_pitch_link
  right_shoulder: right_shoulder_roll_link
  right_elbow: right_elbow_link
  right_wrist: right_wrist_pitch_link
  left_hip: left_hip_roll_link
  left_knee: left_knee_link
  left_ankle: left_ankle_pitch_link
  right_hip: right_hip_roll_link
  right_knee: right_knee_link
  right_ankle: right_ankle_pitch_link

segment_weight: 10.0

# end effectors: position relative to the pelvis, human scaled per limb
end_effectors:
  left_wrist_yaw_link: left_wrist
  right_wrist_yaw_link: right_wrist
  left_ankle_pitch_link: left_ankle
  right_ankle_pitch_link: right_ankle
end_effector_weight: 1.0

posture_weight: 0.002
damping: 0.005
iterations_per_frame: 1
warm_start_iterations: 20
max_joint_velocity: 25.0
height: null
robot_height: 1.32
limb_scale: {arm: 1.0, leg: 1.0, torso: 1.0}
ground_contact: true
# a capture whose root drifts over its own floor: a lower foot holding its height for still_time
# (within still_range, human metres) stands on the floor, which moves there with time_constant;
# a jump never holds its height that long, so it stays a jump
floor_tracking: {enabled: true, still_time: 0.15, still_range: 0.015, time_constant: 0.1}
collision: {enabled: false, torso_radius: 0.11, margin: 0.02}
