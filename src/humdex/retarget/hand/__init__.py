"""Dexterous hand retargeting: glove keypoints to the five fingertips, then to 20 Wuji joints."""
